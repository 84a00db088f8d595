//! The task's metrics from the messages of a run (`up`'s monitor, `report` of a recording):
//! each step's reference (`task/reference`), the end effector's true pose (`sim/truth`) and
//! the joints (`vehicle/state`) meet by step number, whatever order they arrive in, and are
//! scored in step order. Bounded: at most [`MAX_PENDING`] steps of each wait.

use std::collections::BTreeMap;

use kinematics::{Arm, Transform, JOINTS};

use super::{RefPose, TaskMetrics, TaskScore};

/// The most steps of each kind held while their partners are missing.
pub const MAX_PENDING: usize = 64;

/// Steps of a run joined and scored.
#[derive(Debug, Clone)]
pub struct TaskJoin {
    score: TaskScore,
    arm: Arm,
    refs: BTreeMap<u64, RefPose>,
    ees: BTreeMap<u64, Transform>,
    qs: BTreeMap<u64, [f64; JOINTS]>,
    /// The next step to score: an older one arriving late is dropped.
    next: u64,
    received: u64,
}

fn insert_bounded<T>(map: &mut BTreeMap<u64, T>, k: u64, v: T) {
    map.insert(k, v);
    while map.len() > MAX_PENDING {
        map.pop_first();
    }
}

impl TaskJoin {
    /// A join scoring into `score`, the manipulability taken of `arm`.
    pub fn new(score: TaskScore, arm: Arm) -> Self {
        Self {
            score,
            arm,
            refs: BTreeMap::new(),
            ees: BTreeMap::new(),
            qs: BTreeMap::new(),
            next: 0,
            received: 0,
        }
    }

    /// References received so far.
    pub fn references(&self) -> u64 {
        self.received
    }

    /// The reference of step k.
    pub fn reference(&mut self, k: u64, r: RefPose) {
        self.received += 1;
        if k >= self.next {
            insert_bounded(&mut self.refs, k, r);
            self.advance();
        }
    }

    /// The end effector's true pose at step k.
    pub fn truth(&mut self, k: u64, ee: Transform) {
        if k >= self.next {
            insert_bounded(&mut self.ees, k, ee);
            self.advance();
        }
    }

    /// The joints at step k.
    pub fn joints(&mut self, k: u64, q_rad: [f64; JOINTS]) {
        if k >= self.next {
            insert_bounded(&mut self.qs, k, q_rad);
            self.advance();
        }
    }

    fn advance(&mut self) {
        while let Some((&k, _)) = self.refs.first_key_value() {
            match (self.ees.get(&k), self.qs.get(&k)) {
                (Some(ee), Some(q)) => {
                    let (ee, q) = (*ee, *q);
                    if k != self.next {
                        self.score.gap();
                    }
                    if let Some(r) = self.refs.remove(&k) {
                        self.score
                            .record(k, &r, &ee, &q, self.arm.manipulability(&q));
                    }
                    self.next = k + 1;
                    self.ees.retain(|&s, _| s > k);
                    self.qs.retain(|&s, _| s > k);
                }
                // A step whose partners never came: once the next one is complete, it is
                // given up (the coverage's segment through it is broken).
                _ if self.refs.len() >= MAX_PENDING => {
                    self.refs.pop_first();
                    self.score.gap();
                }
                _ => break,
            }
        }
    }

    /// The metrics of the steps scored so far.
    pub fn finish(&self) -> TaskMetrics {
        self.score.finish()
    }

    /// The score (its coverage map).
    pub fn score(&self) -> &TaskScore {
        &self.score
    }
}
