//! `dmcf eval`'s one-step errors on the tiny generated 1D column dataset: a one-step prediction
//! from frame 0 is the rollout's first frame, each later one starts again from the ground truth,
//! and `[eval] one_step = false` leaves them out.

mod common;

use common::train_data::{config, dataset};
use dmcf_core::device::{device, BackendKind};
use dmcf_core::simulator::{host_points, step, tensor_points};
use dmcf_core::Network;
use dmcf_data::metrics::{mean_distance, rmse};
use dmcf_train::eval::{evaluate, one_step, predict};
use dmcf_train::train::dataset::{split_files, SceneData};

#[test]
fn one_step_errors_start_every_step_from_the_ground_truth() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    dataset(dir);
    let cfg = config(dir, "e", &[]);
    let net = Network::init_seeded(&cfg.model, &device(BackendKind::Ndarray).unwrap(), 3);
    let sd = SceneData::read(&split_files(&dir.join("ds"), "test").unwrap()[0], cfg.model.gravity).unwrap();

    // From frame 0: the rollout's first frame.
    let (rolled, _) = predict(&net, &sd, 1).unwrap();
    let first = one_step(&net, &sd, 1).unwrap();
    assert_eq!(first.mean_distance, mean_distance(&rolled[1].pos, &sd.frames[1].pos));
    assert_eq!(first.rmse, rmse(&rolled[1].pos, &sd.frames[1].pos));

    // Over 5 frames: the mean of single steps from each ground-truth frame.
    let dev = net.device();
    let mut want = 0.0;
    for k in 0..5 {
        let f = &sd.frames[k];
        let s = step(&net, &sd.scene, tensor_points(&f.pos, &dev), tensor_points(&f.vel, &dev), k).unwrap();
        want += mean_distance(&host_points(s.pos), &sd.frames[k + 1].pos) / 5.0;
    }
    let got = one_step(&net, &sd, 5).unwrap();
    assert!((got.mean_distance - want).abs() <= 1e-12 * want.max(1e-30), "{} vs {want}", got.mean_distance);
    assert!(got.mean_distance > 0.0 && got.rmse >= got.mean_distance);

    // In the report: per scene and as the mean, or not at all.
    let report = evaluate(&cfg, &net, &dir.join("eval")).unwrap();
    let o = report.one_step.expect("one-step errors by default");
    assert!(report.scenes.iter().all(|s| s.one_step.is_some()));
    assert!(o.mean_distance > 0.0 && o.rmse >= o.mean_distance);
    let off = config(dir, "f", &["eval.one_step=false"]);
    let report = evaluate(&off, &net, &dir.join("eval-off")).unwrap();
    assert!(report.one_step.is_none() && report.scenes.iter().all(|s| s.one_step.is_none()));
    let json = serde_json::to_value(&report).unwrap();
    assert!(json.get("one_step").is_none());
}
