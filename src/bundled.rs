//! The bundled solver output of `model/frf/`, embedded in the binary so that a copied or
//! installed `beamscope` has it: the calibration takes a curve from here instead of solving
//! it where the beam and forcing match (docs/decisions/0003), and the report draws the
//! reference paper's Figs. 11 and 12 from it.
//!
//! Each curve is one folder of `model/frf/`: its `solve.json` (every parameter and the
//! command that regenerates it) and its `branch.csv`.

/// One bundled solver run.
#[derive(Debug, Clone, Copy)]
pub struct BundledCurve {
    /// The folder's name in `model/frf/`, e.g. `fig4-exact-n6-az0.1211`.
    pub name: &'static str,
    pub solve_json: &'static str,
    pub branch_csv: &'static str,
}

macro_rules! curve {
    ($name:literal) => {
        BundledCurve {
            name: $name,
            solve_json: include_str!(concat!("../model/frf/", $name, "/solve.json")),
            branch_csv: include_str!(concat!("../model/frf/", $name, "/branch.csv")),
        }
    };
}

const CURVES: [BundledCurve; 18] = [
    curve!("fig4-exact-n6-az0.1211"),
    curve!("fig7-exact-n6-az0.3027"),
    curve!("fig11-exact-n6-az0.025"),
    curve!("fig11-exact-n6-az0.10"),
    curve!("fig11-exact-n6-az0.20"),
    curve!("fig11-exact-n6-az0.40"),
    curve!("fig11-third-order-n6-az0.025"),
    curve!("fig11-third-order-n6-az0.10"),
    curve!("fig11-third-order-n6-az0.20"),
    curve!("fig11-third-order-n6-az0.40"),
    curve!("fig12-exact-n1-az0.40"),
    curve!("fig12-exact-n2-az0.40"),
    curve!("fig12-exact-n3-az0.40"),
    curve!("fig12-exact-n4-az0.40"),
    curve!("fig12-exact-n5-az0.40"),
    curve!("fig12-exact-n6-az0.40"),
    curve!("fig12-exact-n7-az0.40"),
    curve!("fig12-exact-n8-az0.40"),
];

/// Every bundled curve.
pub fn curves() -> &'static [BundledCurve] {
    &CURVES
}

/// The bundled curves whose folder name starts with `prefix`, sorted by name.
pub fn curves_named(prefix: &str) -> Vec<BundledCurve> {
    let mut v: Vec<BundledCurve> = CURVES
        .iter()
        .filter(|c| c.name.starts_with(prefix))
        .copied()
        .collect();
    v.sort_by_key(|c| c.name);
    v
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_folder_of_model_frf_is_embedded() {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("model/frf");
        let mut on_disk: Vec<String> = std::fs::read_dir(&root)
            .unwrap()
            .flatten()
            .filter(|e| e.path().is_dir())
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .collect();
        on_disk.sort();
        let mut embedded: Vec<String> = curves().iter().map(|c| c.name.to_string()).collect();
        embedded.sort();
        assert_eq!(embedded, on_disk, "add the new folder to CURVES");
        assert_eq!(curves_named("fig12-").len(), 8);
    }
}
