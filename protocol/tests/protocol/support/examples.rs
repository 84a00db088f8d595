//! One message of every type on the wire, every optional field present: the examples the
//! schema and fuzz tests start from.

#![allow(dead_code)]

use protocol::*;
use serde_json::Value;

pub fn header(k: u64) -> Header {
    Header {
        schema: SCHEMA_VERSION,
        k,
        stamp_ns: 1_765_000_000_123_456_789,
        source: "sim".into(),
        incarnation: MAX_SAFE_INTEGER,
        seq: k,
    }
}

pub const R: Rotation = [[1.0, 0.0, 0.0], [0.0, 0.5, -0.5], [0.0, 0.5, 0.5]];

/// One message of every type, every optional field present, as JSON.
pub fn examples() -> Vec<(&'static str, Value)> {
    fn j<M: Message>(m: &M) -> (&'static str, Value) {
        (
            M::NAME,
            serde_json::from_slice(&encode(m)).unwrap_or_else(|e| panic!("{}: {e}", M::NAME)),
        )
    }
    let drops = DropCounts {
        malformed: 1,
        schema_version: 2,
        non_finite: 3,
        stale_sequence: 4,
        short_forecast: 5,
        invalid: 6,
        foreign: 7,
        sequence_jump: 8,
        oversize: 9,
        rate_limited: 10,
    };
    vec![
        j(&VehicleState {
            header: header(1),
            t_secs: 0.05,
            q_rad: [0.1; 6],
            vehicle_position_m: [1.0, 2.0, 3.0],
            vehicle_rotation: R,
            vehicle_eta: [0.0; 6],
            arm_stopped: false,
        }),
        j(&Disturbance {
            header: header(2),
            sample_step: Some(1),
            sample_t_secs: Some(0.05),
            nu: Some([0.1; 6]),
        }),
        j(&Forecast {
            header: header(2),
            model: "ar2".into(),
            start_step: 2,
            dt_secs: 0.05,
            steps: vec![[0.1; 6], [0.2; 6]],
            recursion: Some(LinearRecursion {
                order: 2,
                coefficients: vec![0.5; 12],
                fit_step: 1,
                periods_steps: None,
            }),
        }),
        j(&ArmCommand {
            header: header(2),
            qdot_rad_s: [0.0; 6],
        }),
        j(&ArmJoints {
            header: header(2),
            q_rad: [0.1; 6],
            qdot_rad_s: [0.0; 6],
            arm_stopped: false,
            feedback_age_secs: 0.02,
        }),
        j(&VehicleLink {
            header: header(40),
            requested_hz: 20.0,
            attitude_hz: 19.9,
            position_hz: 20.1,
            interval_requests: 3,
            interval_accepted: 2,
            interval_refused: 0,
            stale_steps: 0,
            held_steps: 1,
            reboots: 0,
            foreign_messages: 0,
            malformed_messages: 0,
            system_id: Some(1),
            link_up: true,
        }),
        j(&Target {
            header: header(0),
            position_m: [0.0; 3],
            rotation: R,
        }),
        j(&PlannerStatus {
            header: header(2),
            horizon: 3,
            selected_source: "ar2".into(),
            used_source: "ar2".into(),
            fallback: false,
            forecast_shift_steps: 0,
            forecast_use: "fresh".into(),
            plan_source: "active-set".into(),
            primary_status: "solved".into(),
            iterations: 4,
            solve_time_us: 3.5,
            step_time_us: 8.0,
            steps: 3,
            fresh_ticks: 2,
            reanchored_ticks: 0,
            shifted_ticks: 0,
            fallback_ticks: 0,
            safe_stops: 0,
            guard_trips: 0,
            conflicting_sources: 3,
            evicted_streams: 1,
            dropped: drops,
        }),
        j(&ForecastSource {
            header: header(0),
            predictor_id: "ar2".into(),
        }),
        j(&ForecastScore {
            header: header(9),
            predictor_id: "ar2".into(),
            samples: vec![5, 4],
            rmse: vec![[0.01; 6], [0.02; 6]],
        }),
        j(&SimTruth {
            header: header(3),
            pos_error_mm: 1.5,
            ang_error_deg: 0.2,
            ee_position_m: [0.5; 3],
            ee_rotation: R,
            missed_tick: false,
            arm_stopped: false,
            estimated: false,
            sample_nu_truth: Some([0.01, 0.02, 0.03, 0.001, 0.002, 0.003]),
        }),
        j(&SimSummary {
            header: header(9),
            pos_mean_mm: 1.0,
            pos_std_mm: 0.5,
            ang_mean_deg: 0.1,
            ang_std_deg: 0.05,
            steps: 9,
            ticks: 10,
            missed_ticks: 0,
            stopped_ticks: 0,
            limit_violations: 0,
            foreign_commands: 7,
            dropped: drops,
            latency_p50_us: 100.0,
            latency_p99_us: 200.0,
            latency_max_us: 300.0,
            wall_secs: 0.5,
            estimated: false,
        }),
        j(&SwitchRequest {
            header: header(0),
            predictor_id: "ar3".into(),
        }),
        j(&RecorderStatus {
            header: header(1),
            file: "run.mcap".into(),
            messages_written: 10,
            messages_dropped: 1,
            messages_unwritten: 2,
            bytes_written: 4096,
            write_failures: 1,
            disk_full: true,
            error: Some("No space left on device".into()),
        }),
        j(&LogLine {
            header: header(0),
            level: "INFO".into(),
            target: "planner".into(),
            message: "started".into(),
            file: Some("planner/src/node.rs".into()),
            line: Some(42),
            dropped: 0,
        }),
        j(&SwitchReply {
            header: header(0),
            ok: true,
            message: "switched".into(),
            selected: "ar3".into(),
        }),
        j(&protocol::fixtures::task_reference()),
        j(&TaskRequest {
            header: header(0),
            action: "start".into(),
        }),
        j(&TaskReply {
            header: header(0),
            ok: true,
            message: "started".into(),
            task: "pile-raster".into(),
            phase: Some("approach".into()),
            path_m: 0.0,
            path_length_m: 1.338,
        }),
    ]
}
