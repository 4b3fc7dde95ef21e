//! terrain_nav's yardstick on real frames (the classifier's, since the simulator is too easy
//! to show what a real scene does): truth drawn as polygons and rasterised, the eval-kit's
//! stroke protocol (strokes from truth on one frame per scene at budgets 0.25–2 % × seeds,
//! every other frame scored), the colour-texture baseline measured in the same run, and the
//! report: budget × seed tables with means and spreads, per-scene means, CSV and the learning
//! curve. `terrain_nav yardstick` is its front end. The geometry's yardstick on real stereo
//! pairs (`stereo_scenes`, `terrain_nav geometry`) sits beside it. No ROS.

pub mod baseline;
pub mod polygon_truth;
pub mod protocol;
pub mod scenes;
pub mod score;
pub mod stereo_scenes;
pub mod strokes;
pub mod yardstick_report;
