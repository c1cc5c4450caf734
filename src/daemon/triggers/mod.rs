//! What starts or stops a job: a ground station's command, the pilot's RC
//! switch, and a mission's waypoint reached. Each is checked here (who sent
//! it, whether the switch has settled, what the mission item is) before the
//! manoeuvre is handed the trigger.

mod gcs;
mod mission;
mod rc;

pub(super) use mission::MissionState;
pub(super) use rc::RcSwitch;
