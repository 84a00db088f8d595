//! How a step's forecast was made: the values of `PlannerStatus.forecast_use`, spelt once.

/// How a step's forecast was made ([`crate::PlannerStatus::forecast_use`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ForecastUse {
    /// The selected stream's forecast for this step.
    Fresh,
    /// A late forecast's model run on the planner's own newest samples.
    Reanchored,
    /// A late forecast with its past rows dropped.
    Shifted,
    /// The planner's own last value.
    Fallback,
}

impl ForecastUse {
    /// Every value, in the order of [`FORECAST_USES`].
    pub const ALL: [ForecastUse; 4] = [
        ForecastUse::Fresh,
        ForecastUse::Reanchored,
        ForecastUse::Shifted,
        ForecastUse::Fallback,
    ];

    /// Its one spelling on the wire (`PlannerStatus.forecast_use`).
    pub const fn as_str(self) -> &'static str {
        match self {
            Self::Fresh => "fresh",
            Self::Reanchored => "re-anchored",
            Self::Shifted => "shifted",
            Self::Fallback => "fallback",
        }
    }

    /// The value of a spelling, if it is one.
    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|u| u.as_str() == s)
    }
}

/// The values of [`crate::PlannerStatus::forecast_use`]: [`ForecastUse::as_str`] of every
/// [`ForecastUse::ALL`].
pub const FORECAST_USES: [&str; 4] = {
    let mut out = [""; 4];
    let mut i = 0;
    while i < ForecastUse::ALL.len() {
        out[i] = ForecastUse::ALL[i].as_str();
        i += 1;
    }
    out
};

#[cfg(test)]
mod tests {
    use super::*;

    /// The wire's spellings of `forecast_use`, as recordings and `up --json` readers know
    /// them: a change here is a schema change.
    #[test]
    fn forecast_uses_are_spelt_as_on_the_wire() {
        let spelt = |u: ForecastUse| match u {
            ForecastUse::Fresh => "fresh",
            ForecastUse::Reanchored => "re-anchored",
            ForecastUse::Shifted => "shifted",
            ForecastUse::Fallback => "fallback",
        };
        for u in ForecastUse::ALL {
            assert_eq!(u.as_str(), spelt(u));
            assert_eq!(ForecastUse::parse(spelt(u)), Some(u));
        }
        assert_eq!(
            FORECAST_USES,
            ["fresh", "re-anchored", "shifted", "fallback"]
        );
        assert_eq!(ForecastUse::parse("Fresh"), None);
    }
}
