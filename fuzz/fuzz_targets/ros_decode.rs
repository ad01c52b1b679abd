//! ROS 2 (CDR) and ROS 1 message decoding on arbitrary bytes.
#![no_main]

use libfuzzer_sys::fuzz_target;
use ksi_record::ros;

fuzz_target!(|data: &[u8]| {
    let _ = ros::decode::<ros::Image>(data);
    let _ = ros::decode::<ros::CompressedImage>(data);
    let _ = ros::decode::<ros::CameraInfo>(data);
    let _ = ros::decode::<ros::Odometry>(data);
    let _ = ros::decode::<ros::NavSatFix>(data);
    let _ = ros::decode::<ros::TfMessage>(data);
    let _ = ksi_record::ros1::decode::<ros::Image>(data);
    let _ = ksi_record::ros1::decode::<ros::CompressedImage>(data);
    let _ = ksi_record::ros1::decode::<ros::CameraInfo>(data);
    let _ = ksi_record::ros1::decode::<ros::Odometry>(data);
    let _ = ksi_record::ros1::decode::<ros::NavSatFix>(data);
    let _ = ksi_record::ros1::decode::<ros::TfMessage>(data);
});
