//! The Riccati solver against an independent solver's numbers
//! (tests/reference/care_reference.py, python-control's `care` via SLICOT).

use nalgebra::DMatrix;
use skein_math::riccati::solve_care;

fn matrix(v: &serde_json::Value) -> DMatrix<f64> {
    let rows: Vec<Vec<f64>> = serde_json::from_value(v.clone()).unwrap();
    let (n, m) = (rows.len(), rows[0].len());
    DMatrix::from_fn(n, m, |i, j| rows[i][j])
}

#[test]
fn matches_python_control_care() {
    let text = include_str!("reference/care_reference.json");
    let doc: serde_json::Value = serde_json::from_str(text).unwrap();
    let cases = doc["cases"].as_array().unwrap();
    assert!(cases.len() >= 4);
    for case in cases {
        let name = case["name"].as_str().unwrap();
        let (a, b, q, r) = (
            matrix(&case["a"]),
            matrix(&case["b"]),
            matrix(&case["q"]),
            matrix(&case["r"]),
        );
        let expected = matrix(&case["p"]);
        let sol = solve_care(&a, &b, &q, &r).unwrap();
        let scale = expected.abs().max().max(1.0);
        let err = (&sol.p - &expected).abs().max() / scale;
        assert!(
            err < 1e-8,
            "{name}: relative error {err:e}\n{}\nvs\n{expected}",
            sol.p
        );
        assert!(
            sol.residual < 1e-8 * scale,
            "{name}: residual {}",
            sol.residual
        );
    }
}
