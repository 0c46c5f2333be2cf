//! At which base-acceleration level does the third-order model depart from the exact one?
//! (the paper's Section 5). For each a_z, both models' frequency responses (N = 6, 8–11 Hz)
//! are computed and their peak w_d, u_d and tip rotation compared; the first levels where
//! each differs by 1 % and 5 % are interpolated. Writes bench/third_order_departure.json.
//!
//! `cargo run --release -p beamscope-model --example third_order_departure`

use beamscope_model::continuation::{continue_branch, ContinuationSettings, Silent};
use beamscope_model::orbit::Peaks;
use beamscope_model::quadrature::QuadratureOrder;
use beamscope_model::{with_model, AnyModel, BeamGroups, Excitation, ModelKind};

fn peak(kind: ModelKind, a_z: f64) -> Peaks {
    let g = BeamGroups::reference();
    let m = AnyModel::new(kind, g, 6, QuadratureOrder::for_modes(6));
    let (w0, w1) = (g.omega_from_hz(8.0), g.omega_from_hz(11.0));
    let exc = Excitation {
        a_z,
        eta_d: 0.0037,
        omega: w0,
        drag: 0.0,
    };
    let s = ContinuationSettings::frequency_sweep(w0, w1);
    let b = with_model!(&m, mm => continue_branch(mm, &exc, &s, None, &mut Silent))
        .map(|b| b.points)
        .unwrap_or_else(|e| e.branch.points);
    let max = |f: &dyn Fn(&Peaks) -> f64| b.iter().map(|p| f(&p.peaks)).fold(0.0, f64::max);
    Peaks {
        w_d: max(&|p| p.w_d),
        u_d: max(&|p| p.u_d),
        rotation_deg: max(&|p| p.rotation_deg),
        // the maxima over a sweep come from different orbits: no one lag goes with them
        w_lag_deg: f64::NAN,
    }
}

fn main() {
    let levels = [0.005, 0.01, 0.02, 0.03, 0.045, 0.06, 0.08, 0.10, 0.15, 0.20];
    let mut rows = Vec::new();
    for &a in &levels {
        let (e, t) = (peak(ModelKind::Exact, a), peak(ModelKind::ThirdOrder, a));
        let d = |x: f64, y: f64| (y / x - 1.0).abs();
        let row = (
            a,
            d(e.w_d, t.w_d),
            d(e.u_d, t.u_d),
            d(e.rotation_deg, t.rotation_deg),
            e,
            t,
        );
        println!(
            "a_z {a:.3}: w_d {:.4} vs {:.4} ({:.2} %), u_d {:.2} %, rotation {:.2} %",
            e.w_d,
            t.w_d,
            100.0 * row.1,
            100.0 * row.2,
            100.0 * row.3
        );
        rows.push(row);
    }
    // first crossing of a threshold, linearly interpolated in a_z
    let first = |k: usize, thr: f64| -> Option<f64> {
        let v = |r: &(f64, f64, f64, f64, Peaks, Peaks)| [r.1, r.2, r.3][k];
        rows.windows(2)
            .find(|w| v(&w[0]) < thr && v(&w[1]) >= thr)
            .map(|w| {
                let (a0, a1, d0, d1) = (w[0].0, w[1].0, v(&w[0]), v(&w[1]));
                a0 + (thr - d0) / (d1 - d0) * (a1 - a0)
            })
    };
    let names = ["w_d_peak", "u_d_peak", "rot_peak_deg"];
    let mut json = String::from("{\n\"levels\": [\n");
    for (i, r) in rows.iter().enumerate() {
        json += &format!(
            "{{\"a_z\":{},\"exact\":[{:.6},{:.6},{:.4}],\"third_order\":[{:.6},{:.6},{:.4}],\"rel_diff\":[{:.5},{:.5},{:.5}]}}{}\n",
            r.0, r.4.w_d, r.4.u_d, r.4.rotation_deg, r.5.w_d, r.5.u_d, r.5.rotation_deg, r.1, r.2, r.3,
            if i + 1 < rows.len() { "," } else { "" }
        );
    }
    json += "],\n\"first_a_z_differing_by\": {\n";
    for (k, n) in names.iter().enumerate() {
        let (p1, p5) = (first(k, 0.01), first(k, 0.05));
        println!("{n}: differs by 1 % from a_z = {p1:?}, by 5 % from a_z = {p5:?}");
        json += &format!(
            "\"{n}\": {{\"one_percent\": {}, \"five_percent\": {}}}{}\n",
            p1.map(|v| format!("{v:.4}")).unwrap_or("null".into()),
            p5.map(|v| format!("{v:.4}")).unwrap_or("null".into()),
            if k < 2 { "," } else { "" }
        );
    }
    json += "}\n}\n";
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../bench");
    std::fs::create_dir_all(&root).unwrap();
    std::fs::write(root.join("third_order_departure.json"), json).unwrap();
}
