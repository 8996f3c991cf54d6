//! The Rapier engine checked by physics: the weld readout against the payload's equilibrium,
//! known extra loads, the world against the kinematic model, determinism, failure reports.

use bimanual_humanoid as humanoid;
use bimanual_kinematics::control::Level;
use bimanual_sim::engine::Engine;
use bimanual_sim::record::{Record, pose_at};
use bimanual_sim::{PhysicsSettings, RapierEngine, RunOptions, Runner, Scenario, Setup, SimError};
use nalgebra::{Vector3, Vector6};

const G: f64 = 9.81;
const HAND_KG: f64 = 1.0;
/// How far each hand's wrench may be from its share of a static load (N, N·m); measured
/// 7.5e-11 N and 3.9e-10 N·m (0.009 N and 0.007 N·m with the weld by 8 Gauss–Seidel iterations).
const SPLIT_N: f64 = 3e-10;
const SPLIT_NM: f64 = 1.5e-9;

/// The paper-rmpc payload held still at its start pose for `seconds`.
fn hold(seconds: f64) -> Scenario {
    let text = Scenario::load("paper-rmpc")
        .unwrap()
        .source_text
        .replace(
            "end = { position_mm = [700, 0, 372], euler_xyz_deg = [0, 0, 15] }",
            "end = { position_mm = [600, 0, 272], euler_xyz_deg = [0, 0, 0] }",
        )
        .replace("duration_s = 10.0", &format!("duration_s = {seconds}"));
    Scenario::parse(&text, "hold").unwrap()
}

fn setup(s: &Scenario, level: Level) -> Setup {
    let robot = humanoid::robot().unwrap();
    Setup::new(&robot, s, &RunOptions::new(level)).unwrap()
}

fn engine(setup: &Setup, settings: PhysicsSettings) -> RapierEngine {
    try_engine(setup, settings).unwrap()
}

fn try_engine(setup: &Setup, settings: PhysicsSettings) -> Result<RapierEngine, SimError> {
    RapierEngine::from_robot(setup, &humanoid::robot().unwrap(), settings)
}

fn run(setup: Setup, engine: RapierEngine) -> Result<Record, SimError> {
    let mut r = Runner::new(setup, Box::new(engine))?;
    r.advance(usize::MAX)?;
    Ok(r.into_record())
}

fn row6(v: &[f64], k: usize, arm: usize) -> Vector6<f64> {
    Vector6::from_column_slice(&v[12 * k + 6 * arm..12 * k + 6 * arm + 6])
}

/// Net force and moment about the payload centre of the hands' wrenches at sample k.
fn net_on_payload(rec: &Record, setup: &Setup, k: usize) -> (Vector3<f64>, Vector3<f64>) {
    let p = pose_at(&rec.payload_actual, k);
    let (mut f, mut m) = (Vector3::zeros(), Vector3::zeros());
    for i in 0..2 {
        let w = row6(&rec.on_payload, k, i);
        let at = (p * setup.grasp.payload_from_hand[i]).translation.vector;
        let fi = Vector3::new(w[0], w[1], w[2]);
        f += fi;
        m += Vector3::new(w[3], w[4], w[5]) + (at - p.translation.vector).cross(&fi);
    }
    (f, m)
}

#[test]
fn world_starts_exactly_where_the_kinematic_model_is() {
    let s = hold(0.1);
    let st = setup(&s, Level::Position);
    let e = engine(
        &st,
        PhysicsSettings {
            settle_s: 0.0,
            ..Default::default()
        },
    );
    for i in 0..2 {
        let mut frames = vec![bimanual_kinematics::Pose::identity(); 7];
        st.chains[i].frames_into(st.q0[i].as_slice(), &mut frames).unwrap();
        for (a, b) in e.link_poses(i).iter().zip(&frames) {
            assert!((a.to_homogeneous() - b.to_homogeneous()).amax() < 1e-12);
        }
        assert!((&e.joint_states()[i].q - nalgebra::DVector::from_column_slice(&st.q0[i])).amax() < 1e-12);
    }
    // After settling at rest with feed-forward, the joints have barely moved and the welds carry
    // the payload from the first sample.
    let settled = engine(&st, PhysicsSettings::default());
    for i in 0..2 {
        assert!((&settled.joint_states()[i].q - nalgebra::DVector::from_column_slice(&st.q0[i])).amax() < 1e-4);
    }
    let f: f64 = settled.sensing().unwrap().on_payload.iter().map(|w| w[2]).sum();
    assert!((f - s.payload.mass_kg * G).abs() < 1e-6 * s.payload.mass_kg * G, "{f}");
}

#[test]
fn static_hold_balances_the_payload_weight() {
    let s = hold(2.0);
    let st = setup(&s, Level::Position);
    let rec = run(st.clone(), engine(&st, PhysicsSettings::default())).unwrap();
    let m = s.payload.mass_kg;
    for k in [1000, 1500, 2000] {
        // The hands hold the payload up: their forces sum to m·g, their moments about the
        // centre cancel (the payload is at rest).
        let (f, mo) = net_on_payload(&rec, &st, k);
        // (The issue asks for 0.5 %; the weld readout does 1.3e-11 N, so promise 1e-6 relative.)
        assert!(
            (f - Vector3::new(0.0, 0.0, m * G)).norm() <= 1e-6 * m * G,
            "net force {f}"
        );
        assert!(mo.norm() < 1e-4, "net moment {mo}");
        // The wrist sensors carry the payload and the hands.
        let sum = row6(&rec.wrench_torso, k, 0) + row6(&rec.wrench_torso, k, 1);
        assert!(
            (sum.fixed_rows::<3>(0) - Vector3::new(0.0, 0.0, (m + 2.0 * HAND_KG) * G)).norm() <= 1e-6 * m * G,
            "sensors {sum}"
        );
        // Each hand's own wrench (the weld's and the carrier's readings separately): the grasp
        // points are symmetric about the centre, so the feed-forward's minimum-norm split is
        // half the weight at each grasp point and no moment; the closed loop adds only the
        // servos' residual internal force.
        for i in 0..2 {
            let w = row6(&rec.on_payload, k, i);
            let expected = Vector6::new(0.0, 0.0, 0.5 * m * G, 0.0, 0.0, 0.0);
            assert!(
                (w.fixed_rows::<3>(0) - expected.fixed_rows::<3>(0)).norm() < SPLIT_N,
                "hand {i} force {w}"
            );
            assert!(w.fixed_rows::<3>(3).norm() < SPLIT_NM, "hand {i} moment {w}");
        }
    }
    let k = 2000;
    let (f, mo) = net_on_payload(&rec, &st, k);
    eprintln!(
        "static hold: net force error {:.3e} N, net moment {:.3e} N·m, left share {:.4} N",
        (f - Vector3::new(0.0, 0.0, m * G)).norm(),
        mo.norm(),
        row6(&rec.on_payload, k, 0)[2]
    );
    // The sensor-axes reading rotated by the sensor frame's orientation (from our FK of the
    // recorded joints) is the torso-axes reading.
    for i in 0..2 {
        let (ws, wt) = (row6(&rec.wrench_sensor, k, i), row6(&rec.wrench_torso, k, i));
        let q = &rec.q[14 * k + 7 * i..14 * k + 7 * i + 7];
        let name = format!("{}_ft_sensor", st.arm_names[i]);
        let r = st.chains[i].fixed_frame_pose(&name, q).unwrap().unwrap().rotation;
        assert!((r * ws.fixed_rows::<3>(0) - wt.fixed_rows::<3>(0)).amax() < 1e-9);
        assert!((r * ws.fixed_rows::<3>(3) - wt.fixed_rows::<3>(3)).amax() < 1e-9);
    }
}

#[test]
fn a_known_extra_load_on_the_payload_shows_in_the_hands_and_sensors() {
    let s = hold(2.0);
    let st = setup(&s, Level::Position);
    let base = run(st.clone(), engine(&st, PhysicsSettings::default())).unwrap();
    let mut e = engine(&st, PhysicsSettings::default());
    let ext = Vector6::new(15.0, -10.0, 25.0, 2.0, -3.0, 1.5);
    e.set_payload_external_wrench(&ext);
    let loaded = run(st.clone(), e).unwrap();
    let k = 2000;
    let (f0, m0) = net_on_payload(&base, &st, k);
    let (f1, m1) = net_on_payload(&loaded, &st, k);
    // At rest the hands cancel the extra load: Δ(hand wrench) = −(extra wrench), about the centre.
    assert!(
        (f1 - f0 + Vector3::new(ext[0], ext[1], ext[2])).norm() < 1e-6,
        "Δf {}",
        f1 - f0
    );
    assert!(
        (m1 - m0 + Vector3::new(ext[3], ext[4], ext[5])).norm() < 1e-4,
        "Δm {}",
        m1 - m0
    );
    let s0 = row6(&base.wrench_torso, k, 0) + row6(&base.wrench_torso, k, 1);
    let s1 = row6(&loaded.wrench_torso, k, 0) + row6(&loaded.wrench_torso, k, 1);
    eprintln!(
        "extra load: Δf error {:.3e} N, Δm error {:.3e} N·m",
        (f1 - f0 + Vector3::new(ext[0], ext[1], ext[2])).norm(),
        (m1 - m0 + Vector3::new(ext[3], ext[4], ext[5])).norm()
    );
    assert!(((s1 - s0).fixed_rows::<3>(0) + Vector3::new(ext[0], ext[1], ext[2])).norm() < 1e-6);
}

#[test]
fn same_inputs_give_bit_identical_runs() {
    let s = Scenario::load("paper-rmac").unwrap();
    let mut s = s;
    s.trajectory = bimanual_kinematics::trajectory::QuinticPose::new(
        *s.trajectory.start(),
        *s.trajectory.end(),
        1.0,
        s.trajectory.path(),
        None,
    )
    .unwrap()
    .into();
    let st = setup(&s, Level::Acceleration);
    let a = run(st.clone(), engine(&st, PhysicsSettings::default())).unwrap();
    let b = run(st.clone(), engine(&st, PhysicsSettings::default())).unwrap();
    assert!(a.q == b.q && a.wrench_sensor == b.wrench_sensor && a.payload_actual == b.payload_actual);
}

#[test]
fn one_multibody_or_two_is_the_same_physics() {
    let mut s = Scenario::load("paper-rmrc").unwrap();
    s.trajectory = bimanual_kinematics::trajectory::QuinticPose::new(
        *s.trajectory.start(),
        *s.trajectory.end(),
        1.0,
        s.trajectory.path(),
        None,
    )
    .unwrap()
    .into();
    let st = setup(&s, Level::Velocity);
    let split = run(st.clone(), engine(&st, PhysicsSettings::default())).unwrap();
    let one = run(
        st.clone(),
        engine(
            &st,
            PhysicsSettings {
                single_multibody: true,
                ..Default::default()
            },
        ),
    )
    .unwrap();
    let dq = split
        .q
        .iter()
        .zip(&one.q)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    let dw = split
        .wrench_torso
        .iter()
        .zip(&one.wrench_torso)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(
        dq < 1e-9 && dw < 1e-6,
        "joint difference {dq} rad, wrench difference {dw} N"
    );
}

#[test]
fn weak_actuators_that_lose_the_payload_stop_the_run_with_time_and_cause() {
    let s = hold(3.0);
    let st = setup(&s, Level::Position);
    let weak = PhysicsSettings {
        effort_scale: 0.1,
        ..Default::default()
    };
    match try_engine(&st, weak).and_then(|e| run(st.clone(), e)) {
        Err(SimError::Diverged { time_s, cause, .. }) => {
            // It cannot even hold still: caught while settling before t = 0.
            assert!(time_s > -0.2 && time_s < 0.0, "{time_s}");
            assert!(
                cause.contains("cannot hold it") && cause.contains("torque limit"),
                "{cause}"
            );
        }
        other => panic!("expected a diverged run, got {:?}", other.map(|r| r.len())),
    }
}

#[test]
fn a_simulation_that_turns_to_nan_stops_at_once_with_the_time() {
    let s = hold(1.0);
    let st = setup(&s, Level::Position);
    let broken = PhysicsSettings {
        gravity: Vector3::new(0.0, 0.0, f64::NAN),
        ..Default::default()
    };
    match try_engine(&st, broken).and_then(|e| run(st.clone(), e)) {
        Err(SimError::Diverged { time_s, cause, .. }) => {
            // The first physics step, which is the first step of settling 0.2 s before t = 0.
            assert!((time_s - (-0.2 + 0.001)).abs() < 1e-12, "stopped at {time_s}");
            assert!(cause.contains("NaN") && cause.contains("settling"), "{cause}");
        }
        other => panic!("expected a diverged run, got {:?}", other.map(|r| r.len())),
    }
}

#[test]
fn the_hands_moments_turn_an_anisotropic_payload_by_euler_s_law() {
    // The paper's motion over 2 s with a payload whose inertia matters: the hands' net moment
    // about the centre must equal d(R I Rᵀ ω)/dt, with ω and R from the payload poses alone.
    let text = Scenario::load("paper-rmac")
        .unwrap()
        .source_text
        .replace(
            "inertia_kg_m2 = [0.013418, 0.013418, 0.013418]",
            "inertia_kg_m2 = [0.6, 0.9, 1.2]",
        )
        .replace("duration_s = 10.0", "duration_s = 2.0");
    let s = Scenario::parse(&text, "anisotropic").unwrap();
    let st = setup(&s, Level::Acceleration);
    let rec = run(st.clone(), engine(&st, PhysicsSettings::default())).unwrap();
    let dt = st.control_period_s;
    let inertia = s.payload.inertia_kg_m2;
    let rot = |k: usize| pose_at(&rec.payload_actual, k).rotation;
    // Angular velocity over (k − 1, k] and the angular momentum it gives at k.
    let omega = |k: usize| bimanual_kinematics::se3::so3_log(&(rot(k) * rot(k - 1).inverse())) / dt;
    let momentum = |k: usize| rot(k) * inertia * rot(k).inverse() * omega(k);
    let (mut worst, mut largest) = (0.0f64, 0.0f64);
    for k in 2..rec.len() {
        let (_, moment) = net_on_payload(&rec, &st, k);
        let euler = (momentum(k) - momentum(k - 1)) / dt;
        worst = worst.max((moment - euler).norm());
        largest = largest.max(euler.norm());
    }
    // Measured 2.7e-3 N·m of up to 0.53 N·m.
    assert!(
        worst < 1e-2,
        "net moment misses Euler's law by {worst:.3e} N·m (largest I·α + ω × Iω: {largest:.3e} N·m)"
    );
}

#[test]
fn a_misplaced_grasp_strains_the_chain_but_the_payload_still_balances() {
    // The right hand holds the payload 1 mm nearer its centre than the controller assumes: the
    // hold points are 1 mm closer together than the hands, and the arms' joint springs pull
    // the payload apart. Newton still holds: the hands' forces sum to m·g; what the offset adds
    // is internal, equal and opposite along the line between the hands.
    let text = hold(1.0).source_text + "\n[simulation]\ngrasp_offset_right_mm = [0, 1, 0]\n";
    let s = Scenario::parse(&text, "offset").unwrap();
    assert_eq!(s.grasp_offset_m[1], Vector3::new(0.0, 1e-3, 0.0));
    let st = setup(&s, Level::Position);
    let rec = run(st.clone(), engine(&st, PhysicsSettings::default())).unwrap();
    let m = s.payload.mass_kg;
    let position = |k: usize| pose_at(&rec.payload_actual, k).translation.vector;
    for k in [2, 500, 1000] {
        // m·a over the period that ends at sample k, from the recorded positions (the
        // integrator's p_k = p_k−1 + v_k·h): the welds have not fully stopped ringing.
        let a = (position(k) - 2.0 * position(k - 1) + position(k - 2)) / 1e-6;
        let (f, _) = net_on_payload(&rec, &st, k);
        assert!(
            (f - m * (a + Vector3::new(0.0, 0.0, G))).norm() <= 2e-5 * m * G,
            "net force {f}"
        );
        let (left, right) = (row6(&rec.on_payload, k, 0), row6(&rec.on_payload, k, 1));
        // Tension: the left hand (+y side) pulls towards +y, the right one towards −y.
        assert!(left[1] > 10.0 && right[1] < -10.0, "{left} {right}");
        // The pulls cancel but for the payload's own ringing (m·a above, milli-newtons).
        assert!(((left[1] + right[1]) / left[1]).abs() < 1e-3, "{left} {right}");
        // The squeeze the runner reports is that pull, with the sign of pressing together.
        assert!(
            (rec.internal[3 * k] + left[1]).abs() < 0.05 * left[1],
            "{} {}",
            rec.internal[3 * k],
            left[1]
        );
    }
    // The closed chain the controller sees from the measured joints is open by the offset.
    let residual_m = Vector3::new(
        rec.residual[6 * 1000],
        rec.residual[6 * 1000 + 1],
        rec.residual[6 * 1000 + 2],
    );
    assert!((residual_m.norm() - 1e-3).abs() < 1e-5, "{residual_m}");
}
