//! The states a job, a case and a diagnosis go through, and the answers the API gives a
//! worker. Stored as text (the store's `state` columns), shown as text (the API's `state`
//! fields, the dashboard, the CLI), compared as enums everywhere in between: a misspelt state
//! is a compile error, not a branch that never runs.

use serde::{Deserialize, Serialize};

/// Text that names no state of the kind.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct UnknownState {
    pub kind: &'static str,
    pub text: String,
}

impl std::fmt::Display for UnknownState {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:?} is not a {} state", self.text, self.kind)
    }
}

impl std::error::Error for UnknownState {}

/// A state enum with its stable text form (the serde name, the stored value).
macro_rules! states {
    ($(#[$meta:meta])* $name:ident, $kind:literal { $($(#[$vmeta:meta])* $variant:ident = $text:literal),+ $(,)? }) => {
        $(#[$meta])*
        #[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
        pub enum $name {
            $($(#[$vmeta])* #[serde(rename = $text)] $variant),+
        }

        impl $name {
            /// Every state, in the order of the lifecycle.
            pub const ALL: &'static [$name] = &[$($name::$variant),+];

            /// The stable text form.
            pub const fn as_str(self) -> &'static str {
                match self {
                    $($name::$variant => $text),+
                }
            }
        }

        impl std::str::FromStr for $name {
            type Err = UnknownState;
            fn from_str(s: &str) -> Result<Self, UnknownState> {
                match s {
                    $($text => Ok($name::$variant),)+
                    _ => Err(UnknownState { kind: $kind, text: s.to_string() }),
                }
            }
        }

        impl TryFrom<String> for $name {
            type Error = UnknownState;
            fn try_from(s: String) -> Result<Self, UnknownState> {
                s.parse()
            }
        }

        impl std::fmt::Display for $name {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str(self.as_str())
            }
        }
    };
}

states! {
    /// Where a case is: waiting for a worker, leased, or finished either way. A case is shared
    /// by every job that holds it; a job's cancellation does not change the stored state.
    CaseState, "case" {
        Queued = "queued",
        Running = "running",
        Done = "done",
        Failed = "failed",
        /// Only as a job shows its case: the job was cancelled before the case finished
        /// (never stored; the case itself runs on for any other job that holds it).
        Cancelled = "cancelled",
    }
}

/// A new case is queued.
impl Default for CaseState {
    fn default() -> Self {
        CaseState::Queued
    }
}

impl CaseState {
    /// Done or failed: it has its end, and no worker will run it again.
    pub fn is_finished(self) -> bool {
        matches!(self, CaseState::Done | CaseState::Failed)
    }

    /// Queued or running: it still counts against the queue's limit.
    pub fn is_open(self) -> bool {
        matches!(self, CaseState::Queued | CaseState::Running)
    }
}

states! {
    /// Where a job is, from its cases' states (and its ranking: a job reads done or failed
    /// only once its ranking is stored).
    JobState, "job" {
        Queued = "queued",
        Running = "running",
        Done = "done",
        /// Every case finished and at least one failed.
        Failed = "failed",
        Cancelled = "cancelled",
    }
}

impl JobState {
    /// No case of the job will run any more.
    pub fn is_finished(self) -> bool {
        matches!(
            self,
            JobState::Done | JobState::Failed | JobState::Cancelled
        )
    }
}

states! {
    /// Where a diagnosis is (issue 6): its probe jobs running, its recalibration jobs running,
    /// or finished with a report or a reason.
    DiagnosisState, "diagnosis" {
        Probing = "probing",
        Recalibrating = "recalibrating",
        Done = "done",
        Failed = "failed",
    }
}

impl DiagnosisState {
    pub fn is_finished(self) -> bool {
        matches!(self, DiagnosisState::Done | DiagnosisState::Failed)
    }
}

states! {
    /// How a worker's attempt at a case ended.
    Outcome, "outcome" {
        Done = "done",
        Failed = "failed",
    }
}

states! {
    /// The API's answer to a heartbeat.
    HeartbeatStatus, "heartbeat" {
        /// The lease runs on.
        Renewed = "renewed",
        /// The lease is gone (expired and taken by another worker, or the case finished).
        Lost = "lost",
        /// No live job wants the case any more: stop it.
        Cancelled = "cancelled",
    }
}

states! {
    /// The API's answer to a result.
    ResultStatus, "result" {
        Accepted = "accepted",
        /// A retryable failure: the case is queued again.
        Requeued = "requeued",
        /// The case already had a result; this one is ignored.
        Duplicate = "duplicate",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn text_forms_round_trip_through_serde_and_from_str() {
        for s in CaseState::ALL {
            let json = serde_json::to_string(s).expect("serialise");
            assert_eq!(json, format!("\"{}\"", s.as_str()));
            assert_eq!(s.as_str().parse::<CaseState>(), Ok(*s));
        }
        for s in JobState::ALL {
            assert_eq!(serde_json::to_value(s).expect("serialise"), s.as_str());
            assert_eq!(JobState::try_from(s.to_string()), Ok(*s));
        }
        for s in DiagnosisState::ALL {
            assert_eq!(s.as_str().parse::<DiagnosisState>(), Ok(*s));
        }
        let e = "finished"
            .parse::<CaseState>()
            .expect_err("not a case state");
        assert_eq!(e.to_string(), "\"finished\" is not a case state");
        assert!(serde_json::from_str::<JobState>("\"Done\"").is_err());
    }

    #[test]
    fn finished_and_open_case_states() {
        let finished: Vec<_> = CaseState::ALL.iter().filter(|s| s.is_finished()).collect();
        assert_eq!(finished, [&CaseState::Done, &CaseState::Failed]);
        let open: Vec<_> = CaseState::ALL.iter().filter(|s| s.is_open()).collect();
        assert_eq!(open, [&CaseState::Queued, &CaseState::Running]);
        assert!(JobState::Cancelled.is_finished() && !JobState::Running.is_finished());
    }
}
