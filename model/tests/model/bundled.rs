//! The bundled solver output in model/frf/ is reproducible: one curve is recomputed from
//! the settings its own solve.json records and must match the committed CSV to 1e-6.

use beamscope_model::continuation::{continue_branch, ContinuationSettings, Silent};
use beamscope_model::frf::{from_csv, rows};
use beamscope_model::quadrature::QuadratureOrder;
use beamscope_model::{BeamGroups, ExactModel, Excitation};
use std::path::Path;

#[test]
fn bundled_curve_is_regenerated_to_1e6() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("frf/fig11-exact-n6-az0.025");
    let record: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("solve.json")).unwrap()).unwrap();
    assert!(record["regenerate"]
        .as_str()
        .unwrap()
        .starts_with("beamscope solve"));
    let groups: BeamGroups = serde_json::from_value(record["beam"].clone()).unwrap();
    let order: QuadratureOrder = serde_json::from_value(record["quadrature"].clone()).unwrap();
    let settings: ContinuationSettings =
        serde_json::from_value(record["continuation"].clone()).unwrap();
    let modes = record["modes"].as_u64().unwrap() as usize;
    assert_eq!(record["model"], "exact");
    let exc = Excitation {
        a_z: record["a_z"].as_f64().unwrap(),
        eta_d: record["eta_d"].as_f64().unwrap(),
        omega: settings.start,
        drag: 0.0,
    };
    let model = ExactModel::new(groups, modes, order);
    let branch = continue_branch(&model, &exc, &settings, None, &mut Silent).expect("continuation");
    let fresh = rows(&branch, &groups);
    let bundled = from_csv(&std::fs::read_to_string(dir.join("branch.csv")).unwrap()).unwrap();
    assert_eq!(fresh.len(), bundled.len());
    for (a, b) in fresh.iter().zip(&bundled) {
        assert!((a.omega - b.omega).abs() < 1e-6);
        assert!(
            (a.w_d_peak - b.w_d_peak).abs() < 1e-6,
            "{} vs {}",
            a.w_d_peak,
            b.w_d_peak
        );
        assert!((a.u_d_peak - b.u_d_peak).abs() < 1e-6);
        assert!((a.rot_peak_deg - b.rot_peak_deg).abs() < 1e-6 * 57.3);
        assert_eq!(a.stable, b.stable);
    }
}
