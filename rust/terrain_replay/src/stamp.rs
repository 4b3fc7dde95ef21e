//! A message's stamp as bag time: how recorded messages are matched to the truth frame of their
//! stamp (and how evaluation, maps and the demo agree on it).

use terrain_bag::Time;
use terrain_ros::msgs::std_msgs::Header;

pub fn bag_time(h: &Header) -> Time {
    Time { sec: h.stamp.sec, nsec: h.stamp.nsec }
}
