//! The planner process's own entry, `planner::node::run`, driven in-process against a
//! scripted session over loopback: the script plays the simulator and a predictor, and reads
//! back the commands and statuses the node publishes.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::time::Duration;

use kinematics::Transform;
use node_kit::{ClockKind, CommonArgs, Mode, Source};
use planner::node::{run, PlannerNodeOptions};
use protocol::{
    encode, ArmCommand, Disturbance, Forecast, Keys, LinearRecursion, PlannerStatus, Target,
    VehicleState,
};
use zenoh::handlers::FifoChannelHandler;
use zenoh::pubsub::Subscriber;
use zenoh::sample::Sample;

const WAIT: Duration = Duration::from_secs(10);

fn options(clock: ClockKind) -> PlannerNodeOptions {
    PlannerNodeOptions {
        system: kinematics::fixtures::reference_system(),
        mpc: planner::fixtures::small_mpc(),
        id: "planner".into(),
        clock,
        predictor: "ar2".into(),
        forecast_wait: Duration::from_millis(25),
        stale_periods: 2,
        model_stale_periods: 10,
        score_window: 200,
        score_every: 20,
        startup_timeout: Duration::from_secs(5),
        task: Err("none in this test".into()),
        task_at_start: false,
    }
}

fn net(listen: Vec<String>, connect: Vec<String>) -> zenoh::Config {
    CommonArgs {
        robot: "node-test".into(),
        connect,
        listen,
        mode: Mode::Peer,
        zenoh_config: None,
        secure: None,
        cert: None,
        default_cert: None,
    }
    .zenoh_config()
    .unwrap()
}

/// The reference scenario's q0 (1.5708 is its literal value, not pi/2).
#[allow(clippy::approx_constant)]
const Q0: [f64; 6] = [0.0, -1.2, 1.6, -0.4, 1.5708, 0.0];

/// The simulator's and a predictor's side of the bus.
struct Script {
    session: zenoh::Session,
    keys: Keys,
    sim: Source,
    pred: Source,
    commands: Subscriber<FifoChannelHandler<Sample>>,
    statuses: Subscriber<FifoChannelHandler<Sample>>,
}

impl Script {
    async fn put<M: protocol::Message>(&self, key: String, m: &M) {
        self.session.put(key, encode(m)).await.unwrap();
    }

    fn state(&self, k: u64) -> VehicleState {
        let vehicle = Transform::identity();
        let (vehicle_position_m, vehicle_rotation) = vehicle.to_arrays();
        VehicleState {
            header: self.sim.header(k, k),
            t_secs: k as f64 * 0.05,
            q_rad: Q0,
            vehicle_position_m,
            vehicle_rotation,
            vehicle_eta: [0.0; 6],
            arm_stopped: false,
        }
    }

    async fn target(&self) {
        let ee = kinematics::fixtures::reference_system().ee_transform(&Transform::identity(), &Q0);
        let (mut position_m, rotation) = ee.to_arrays();
        position_m[2] += 0.01; // 10 mm off: the plan must move the arm
        self.put(
            self.keys.target(),
            &Target {
                header: self.sim.header(0, 0),
                position_m,
                rotation,
            },
        )
        .await;
    }

    async fn sample(&self, k: u64, nu: [f64; 6]) {
        let d = Disturbance {
            header: self.sim.header(k, k),
            sample_step: k.checked_sub(1),
            sample_t_secs: k.checked_sub(1).map(|s| s as f64 * 0.05),
            nu: k.checked_sub(1).map(|_| nu),
        };
        self.put(self.keys.disturbance(), &d).await;
    }

    /// Step `k`: its sample `nu`, then its state.
    async fn send_step(&self, k: u64, nu: [f64; 6]) {
        self.sample(k, nu).await;
        self.put(self.keys.vehicle_state(), &self.state(k)).await;
    }

    /// [`Self::send_step`], then the planner's status of it.
    async fn step(&self, k: u64, nu: [f64; 6]) -> PlannerStatus {
        self.send_step(k, nu).await;
        self.status().await
    }

    async fn forecast(&self, start_step: u64, rows: usize, nu: [f64; 6]) {
        self.forecast_with(start_step, rows, nu, None).await;
    }

    async fn forecast_with(
        &self,
        start_step: u64,
        rows: usize,
        nu: [f64; 6],
        recursion: Option<LinearRecursion>,
    ) {
        let f = Forecast {
            header: self.pred.header(start_step, start_step),
            model: "ar2".into(),
            start_step,
            dt_secs: 0.05,
            steps: vec![nu; rows],
            recursion,
        };
        self.put(self.keys.forecast("ar2"), &f).await;
    }

    async fn next<M: protocol::Message>(sub: &Subscriber<FifoChannelHandler<Sample>>) -> M {
        let s = tokio::time::timeout(WAIT, sub.recv_async())
            .await
            .expect("timely")
            .unwrap();
        protocol::decode(&s.payload().to_bytes()).unwrap()
    }

    async fn status(&self) -> PlannerStatus {
        Self::next(&self.statuses).await
    }

    async fn command(&self) -> ArmCommand {
        Self::next(&self.commands).await
    }
}

/// Starts a planner node on its own session and the script on another, connected over a
/// free loopback port; returns the script, the predictor's liveliness token and the stop.
async fn start(
    clock: ClockKind,
) -> (
    Script,
    zenoh::liveliness::LivelinessToken,
    tokio::sync::oneshot::Sender<()>,
    tokio::task::JoinHandle<planner::node::PlannerReport>,
) {
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let node_session = zenoh::open(net(vec![endpoint.clone()], vec![]))
        .await
        .unwrap();
    let session = zenoh::open(net(vec![], vec![endpoint])).await.unwrap();
    let keys = Keys::new("node-test").unwrap();
    let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
    let node_keys = keys.clone();
    let node = tokio::spawn(async move {
        let r = run(options(clock), &node_session, &node_keys, async {
            let _ = stopped.await;
        })
        .await;
        r.unwrap()
    });
    let pred = Source::new("ar2").unwrap();
    let token = session
        .liveliness()
        .declare_token(pred.token_key(&keys, "predictor"))
        .await
        .unwrap();
    let commands = session
        .declare_subscriber(keys.arm_command())
        .await
        .unwrap();
    let statuses = session
        .declare_subscriber(keys.planner_status())
        .await
        .unwrap();
    // The planner announces itself once its selected predictor is alive.
    let alive = session
        .liveliness()
        .declare_subscriber(keys.alive_of("planner", "*"))
        .history(true)
        .await
        .unwrap();
    tokio::time::timeout(WAIT, alive.recv_async())
        .await
        .expect("the planner comes up")
        .unwrap();
    tokio::time::sleep(Duration::from_millis(200)).await;
    let script = Script {
        session,
        keys,
        sim: Source::new("sim").unwrap(),
        pred,
        commands,
        statuses,
    };
    (script, token, stop, node)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn lockstep_plans_on_the_forecast_falls_back_when_it_goes_and_resends_without_solving() {
    let (s, token, stop, node) = start(ClockKind::Lockstep).await;
    let nu = [0.01, 0.0, 0.02, 0.0, 0.01, 0.0];
    s.target().await;
    // Step 0: the state alone is not planned (lockstep waits for the forecast).
    s.send_step(0, nu).await;
    tokio::time::sleep(Duration::from_millis(100)).await;
    assert!(
        s.statuses.try_recv().unwrap().is_none(),
        "lockstep waits for the forecast"
    );
    s.forecast(0, 5, nu).await;
    let st = s.status().await;
    assert_eq!(
        (st.header.k, st.used_source.as_str(), st.fallback),
        (0, "ar2", false)
    );
    let c0 = s.command().await;
    assert_eq!(c0.header.k, 0);
    assert!(
        c0.qdot_rad_s.iter().any(|q| q.abs() > 1e-6),
        "a 10 mm error moves the arm"
    );
    // A resent state of step 0: the same command again, no second solve (no status).
    s.put(s.keys.vehicle_state(), &s.state(0)).await;
    let again = s.command().await;
    assert_eq!((again.header.k, again.qdot_rad_s), (0, c0.qdot_rad_s));
    assert!(again.header.seq > c0.header.seq);
    // The predictor goes: step 1 is planned at once on the fallback.
    drop(token);
    tokio::time::sleep(Duration::from_millis(300)).await;
    let st = s.step(1, nu).await;
    assert_eq!(
        (st.header.k, st.used_source.as_str(), st.fallback),
        (1, "fallback-last", true)
    );
    assert_eq!(st.fallback_ticks, 1);
    assert_eq!(s.command().await.header.k, 1);
    // It returns: step 2 waits for its forecast and uses it.
    let token = s
        .session
        .liveliness()
        .declare_token(s.pred.token_key(&s.keys, "predictor"))
        .await
        .unwrap();
    tokio::time::sleep(Duration::from_millis(300)).await;
    s.send_step(2, nu).await;
    s.forecast(2, 5, nu).await;
    let st = s.status().await;
    assert_eq!(
        (st.header.k, st.used_source.as_str(), st.fallback),
        (2, "ar2", false)
    );
    // A malformed forecast is counted, not used.
    s.session
        .put(s.keys.forecast("ar2"), b"{not json".to_vec())
        .await
        .unwrap();
    s.send_step(3, nu).await;
    s.forecast(3, 5, nu).await;
    let st = s.status().await;
    assert_eq!((st.header.k, st.dropped.malformed), (3, 1));
    drop(token);
    stop.send(()).unwrap();
    let report = tokio::time::timeout(WAIT, node).await.unwrap().unwrap();
    assert_eq!(
        (report.steps, report.fallback_ticks, report.shifted_ticks),
        (4, 1, 0)
    );
    assert_eq!(report.used_sources.get("ar2"), Some(&3));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn realtime_shifts_a_late_forecast_and_falls_back_on_a_stale_one() {
    let (s, _token, stop, node) = start(ClockKind::Realtime).await;
    let nu = [0.01, 0.0, 0.02, 0.0, 0.01, 0.0];
    s.target().await;
    s.forecast(4, 5, nu).await;
    tokio::time::sleep(Duration::from_millis(100)).await;
    // Step 5 has no forecast of its own: after the wait, step 4's is shifted by one.
    let st = s.step(5, nu).await;
    assert_eq!(
        (st.header.k, st.forecast_shift_steps, st.fallback),
        (5, 1, false)
    );
    // Step 9: step 4's forecast is 5 periods old, beyond stale_periods = 2.
    let st = s.step(9, nu).await;
    assert_eq!((st.header.k, st.used_source.as_str()), (9, "fallback-last"));
    stop.send(()).unwrap();
    let report = tokio::time::timeout(WAIT, node).await.unwrap().unwrap();
    assert_eq!(
        (report.steps, report.shifted_ticks, report.fallback_ticks),
        (2, 1, 1)
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_forecast_far_beyond_the_recent_samples_is_planned_as_last_value_and_counted() {
    let (s, _token, stop, node) = start(ClockKind::Lockstep).await;
    let nu = [0.01, 0.0, 0.02, 0.0, 0.01, 0.0];
    s.target().await;
    // Steps 1..=3 (step 1 brings the first sample: a forecast before any sample is beyond the
    // guard's bound by itself).
    for k in 1..4 {
        s.send_step(k, nu).await;
        s.forecast(k, 5, nu).await;
        let st = s.status().await;
        assert_eq!((st.header.k, st.guard_trips), (k, 0));
        s.command().await;
    }
    // 50 m/s against samples of 0.02: beyond 3 x the peak, replaced by last value.
    s.send_step(4, nu).await;
    s.forecast(4, 5, [50.0; 6]).await;
    let st = s.status().await;
    assert_eq!(
        (st.header.k, st.guard_trips, st.used_source.as_str()),
        (4, 1, "ar2")
    );
    assert_within_speed_limits(&s.command().await);
    stop.send(()).unwrap();
    tokio::time::timeout(WAIT, node).await.unwrap().unwrap();
}

/// Every joint rate of `c` is finite and within the 1.2 rad/s limit.
fn assert_within_speed_limits(c: &ArmCommand) {
    assert!(
        c.qdot_rad_s
            .iter()
            .all(|q| q.is_finite() && q.abs() <= 1.2 + 1e-9),
        "{c:?}"
    );
}

/// An AR(1) recursion with coefficient `a` on every axis, fitted up to `fit_step`.
fn ar1(a: f64, fit_step: u64) -> Option<LinearRecursion> {
    Some(LinearRecursion {
        order: 1,
        coefficients: vec![a; 6],
        fit_step,
        periods_steps: None,
    })
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn realtime_re_anchors_a_late_model_and_refuses_a_bad_or_unstable_one() {
    let (s, _token, stop, node) = start(ClockKind::Realtime).await;
    let nu = [0.01, 0.0, 0.02, 0.0, 0.01, 0.0];
    s.target().await;
    for k in 1..=5 {
        s.sample(k, nu).await;
    }
    // Step 4's forecast (fitted up to sample 3) with its model, 2 steps late for step 6.
    s.forecast_with(4, 5, [0.0; 6], ar1(0.5, 3)).await;
    tokio::time::sleep(Duration::from_millis(100)).await;
    let st = s.step(6, nu).await;
    assert_eq!(
        (
            st.header.k,
            st.forecast_use.as_str(),
            st.forecast_shift_steps
        ),
        (6, "re-anchored", 2)
    );
    assert_eq!((st.used_source.as_str(), st.reanchored_ticks), ("ar2", 1));
    s.command().await;
    // A model of the wrong order for its coefficients is refused with its forecast (counted):
    // the step goes on with the forecast before it.
    let mut bad = ar1(0.5, 5);
    if let Some(r) = bad.as_mut() {
        r.order = 2;
    }
    s.forecast_with(6, 5, [0.0; 6], bad).await;
    // A non-finite coefficient cannot even be written as JSON: refused as malformed.
    let f = Forecast {
        header: s.pred.header(6, 6),
        model: "ar2".into(),
        start_step: 6,
        dt_secs: 0.05,
        steps: vec![[0.0; 6]; 5],
        recursion: ar1(0.5, 5),
    };
    let text = String::from_utf8(encode(&f))
        .unwrap()
        .replace("\"coefficients\":[0.5", "\"coefficients\":[1e999");
    s.session.put(s.keys.forecast("ar2"), text).await.unwrap();
    tokio::time::sleep(Duration::from_millis(100)).await;
    let st = s.step(7, nu).await;
    assert_eq!((st.header.k, st.forecast_use.as_str()), (7, "re-anchored"));
    assert_eq!(st.forecast_shift_steps, 3, "still step 4's model");
    assert_eq!((st.dropped.invalid, st.dropped.malformed), (1, 1));
    s.command().await;
    // An unstable recursion (3x a step) runs beyond the guard's bound: last value, counted,
    // and a command within the limits.
    s.forecast_with(7, 5, [0.0; 6], ar1(3.0, 6)).await;
    tokio::time::sleep(Duration::from_millis(100)).await;
    let st = s.step(8, nu).await;
    assert_eq!((st.header.k, st.forecast_use.as_str()), (8, "re-anchored"));
    assert_eq!(st.guard_trips, 1, "{st:?}");
    assert_within_speed_limits(&s.command().await);
    stop.send(()).unwrap();
    let report = tokio::time::timeout(WAIT, node).await.unwrap().unwrap();
    assert_eq!((report.reanchored_ticks, report.shifted_ticks), (3, 0));
}
