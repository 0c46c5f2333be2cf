//! Where each extraction method stops meeting its targets: one scene parameter at a time
//! (noise, contrast, optical blur, motion blur, bend angle) is pushed from the reference
//! scene's value until the method fails, on footage rendered with exact truth. Writes
//! bench/boundaries.json; `scripts/bench.sh` runs it, and tests/boundaries.rs checks a
//! value just inside and one just outside each boundary found here.
//!
//! `cargo run --release --example failure_boundaries [-- --quick] [noise contrast ...]`

use beamscope::extract::{ExtractOptions, Method};
use beamscope::synth::evaluate::{trial, Targets, CANNY_TARGETS, RIDGE_TARGETS};
use beamscope::synth::sweep::{scene_with, Knob};
use beamscope::synth::Scene;

fn main() -> anyhow::Result<()> {
    let quick = std::env::args().any(|a| a == "--quick");
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let methods: [(Method, &str, Targets); 2] = [
        (Method::Ridge, "ridge", RIDGE_TARGETS),
        (Method::Canny, "canny", CANNY_TARGETS),
    ];
    let mut out = serde_json::Map::new();
    // `-- noise bend` sweeps only those (and writes only them)
    let only: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with("--"))
        .collect();
    for knob in Knob::ALL {
        if !only.is_empty() && !only.iter().any(|o| o == knob.name()) {
            continue;
        }
        let values = knob.sweep(quick);
        let mut rows = Vec::new();
        let mut boundary = serde_json::Map::new();
        for (method, name, targets) in methods {
            let mut last_inside = None;
            let mut first_outside = None;
            for &v in &values {
                let scene: Scene = scene_with(root, knob, v)?;
                let dir = tempfile::tempdir()?;
                let opts = ExtractOptions {
                    method,
                    mm_per_px: Some(scene.camera.mm_per_px),
                    ..Default::default()
                };
                let t = trial(&scene, &opts, dir.path())?;
                let meets = t.meets(&targets);
                let a = &t.accuracy;
                eprintln!(
                    "{} = {v}: {name} centreline {:.3} px, tip w {:.3} u {:.3} px, rotation {:.3} deg, ok {} low {} lost {}, ok>1px {}, snr {:?}{}",
                    knob.name(), a.centreline_rms_px, a.tip_w_rms_px, a.tip_u_rms_px,
                    a.tip_rotation_rms_deg, t.ok, t.low_quality, t.lost, t.ok_but_over_1px,
                    t.line_snr.map(|s| s.round()),
                    if meets { "  meets" } else { "" }
                );
                if meets && first_outside.is_none() {
                    last_inside = Some(v);
                } else if !meets && first_outside.is_none() {
                    first_outside = Some(v);
                }
                rows.push(serde_json::json!({
                    "value": v, "method": name, "meets_targets": meets,
                    "centreline_rms_px": a.centreline_rms_px, "centreline_max_px": a.centreline_max_px,
                    "tip_w_rms_px": a.tip_w_rms_px, "tip_u_rms_px": a.tip_u_rms_px,
                    "tip_rotation_rms_deg": a.tip_rotation_rms_deg,
                    "ok": t.ok, "low_quality": t.low_quality, "lost": t.lost,
                    "ok_but_over_1px": t.ok_but_over_1px, "line_snr": t.line_snr,
                    "error": t.error,
                }));
            }
            boundary.insert(
                name.into(),
                serde_json::json!({"last_inside": last_inside, "first_outside": first_outside,
                                   "targets": targets}),
            );
        }
        out.insert(
            knob.name().into(),
            serde_json::json!({"unit": knob.unit(), "what": knob.what(), "frames": knob.frames(),
                               "boundary": boundary, "trials": rows}),
        );
    }
    let text = serde_json::to_string_pretty(&serde_json::Value::Object(out))?;
    let path = if only.is_empty() {
        root.join("bench/boundaries.json")
    } else {
        std::env::temp_dir().join("boundaries-partial.json")
    };
    beamscope::io::write_atomic(&path, text.as_bytes())?;
    eprintln!("-> {}", path.display());
    Ok(())
}
