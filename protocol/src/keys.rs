//! Every key expression of auvms, under `auvms/<robot>/`.

/// Checks that `id` can stand as one chunk of a key expression: non-empty, printable ASCII
/// without `/ * $ ? #` or white space.
pub fn validate_chunk(what: &str, id: &str) -> Result<(), String> {
    if id.is_empty() {
        return Err(format!("{what} is empty"));
    }
    if let Some(c) = id
        .chars()
        .find(|c| !c.is_ascii_graphic() || matches!(c, '/' | '*' | '$' | '?' | '#'))
    {
        return Err(format!(
            "{what} '{id}' has '{}': ids are one key-expression chunk (letters, digits, - _ . and \
             the like; no / * $ ? # or spaces)",
            c.escape_default()
        ));
    }
    Ok(())
}

/// The key expressions of one robot.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Keys {
    prefix: String,
}

impl Keys {
    /// The keys of robot `robot` (validated as a chunk).
    pub fn new(robot: &str) -> Result<Self, String> {
        validate_chunk("robot id", robot)?;
        Ok(Self {
            prefix: format!("auvms/{robot}"),
        })
    }

    /// `auvms/<robot>`.
    pub fn prefix(&self) -> &str {
        &self.prefix
    }

    /// Everything of this robot: `auvms/<robot>/**`.
    pub fn all(&self) -> String {
        format!("{}/**", self.prefix)
    }

    /// Measured vehicle and arm state, one per control step (simulator -> planner).
    pub fn vehicle_state(&self) -> String {
        format!("{}/vehicle/state", self.prefix)
    }

    /// The newest disturbance sample known at a step (simulator -> predictors, planner).
    pub fn disturbance(&self) -> String {
        format!("{}/disturbance", self.prefix)
    }

    /// The forecast stream of one predictor.
    pub fn forecast(&self, predictor_id: &str) -> String {
        format!("{}/forecast/{predictor_id}", self.prefix)
    }

    /// Every forecast stream.
    pub fn forecast_all(&self) -> String {
        format!("{}/forecast/*", self.prefix)
    }

    /// The predictor id of a forecast key, if it is one.
    pub fn forecast_id<'a>(&self, key: &'a str) -> Option<&'a str> {
        key.strip_prefix(self.prefix.as_str())?
            .strip_prefix("/forecast/")
            .filter(|id| !id.contains('/'))
    }

    /// Joint-rate commands (planner -> simulator or arm driver).
    pub fn arm_command(&self) -> String {
        format!("{}/arm/command", self.prefix)
    }

    /// The end-effector target pose.
    pub fn target(&self) -> String {
        format!("{}/target", self.prefix)
    }

    /// The planner's status, one per step.
    pub fn planner_status(&self) -> String {
        format!("{}/planner/status", self.prefix)
    }

    /// The forecast source the planner uses (published on change).
    pub fn planner_forecast_source(&self) -> String {
        format!("{}/planner/forecast-source", self.prefix)
    }

    /// The planner's queryable for switching predictors.
    pub fn planner_switch(&self) -> String {
        format!("{}/planner/switch", self.prefix)
    }

    /// The shadow score of one forecast stream.
    pub fn forecast_score(&self, predictor_id: &str) -> String {
        format!("{}/forecast-score/{predictor_id}", self.prefix)
    }

    /// Every shadow score.
    pub fn forecast_score_all(&self) -> String {
        format!("{}/forecast-score/*", self.prefix)
    }

    /// Ground truth of the simulation, one per step.
    pub fn sim_truth(&self) -> String {
        format!("{}/sim/truth", self.prefix)
    }

    /// The simulator's summary at the end of a run.
    pub fn sim_summary(&self) -> String {
        format!("{}/sim/summary", self.prefix)
    }

    /// The liveliness token of one component.
    pub fn alive(&self, component: &str, id: &str) -> String {
        format!("{}/alive/{component}/{id}", self.prefix)
    }

    /// Every liveliness token of this robot.
    pub fn alive_all(&self) -> String {
        format!("{}/alive/**", self.prefix)
    }

    /// `(component, id)` of a liveliness key.
    pub fn parse_alive<'a>(&self, key: &'a str) -> Option<(&'a str, &'a str)> {
        let rest = key
            .strip_prefix(self.prefix.as_str())?
            .strip_prefix("/alive/")?;
        rest.split_once('/')
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_and_chunks() {
        let k = Keys::new("spir").expect("valid");
        assert_eq!(k.forecast("ar2"), "auvms/spir/forecast/ar2");
        assert_eq!(
            k.forecast_id("auvms/spir/forecast/onboard-ar2"),
            Some("onboard-ar2")
        );
        assert_eq!(k.forecast_id("auvms/spir/forecast-score/x"), None);
        assert_eq!(
            k.parse_alive("auvms/spir/alive/predictor/ar2"),
            Some(("predictor", "ar2"))
        );
        for bad in ["", "a/b", "a*", "x y", "$z", "q?"] {
            assert!(Keys::new(bad).is_err(), "{bad}");
        }
    }
}
