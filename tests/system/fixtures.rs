//! The fixtures the crates' tests share are the production reference: the reference arm and
//! mount of kinematics::fixtures are the system configs/reference.toml describes.

use crate::common;

#[test]
fn the_shared_reference_arm_is_the_reference_scenarios() {
    let _any = common::parallel();
    let scenario = auvms::scenario::Scenario::reference();
    assert_eq!(
        kinematics::fixtures::reference_system(),
        scenario.system().expect("its system")
    );
}
