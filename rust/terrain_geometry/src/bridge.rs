//! The one narrow bridge to the C++ side (`cpp/ground_plane.{h,cc}`, PCL; `cpp/stereo_sgbm.{h,cc}`,
//! OpenCV). Everything here is plain data; the safe API is in [`crate::ground`], [`crate::pcd`] and
//! [`crate::stereo`].

#[cxx::bridge(namespace = "terrain")]
pub(crate) mod ffi {
    /// Hough ground-plane search settings (see `GroundParams` for meanings and defaults).
    #[derive(Debug, Clone)]
    struct HoughParams {
        voxel_m: f32,
        expected_normal_x: f64,
        expected_normal_y: f64,
        expected_normal_z: f64,
        max_tilt_deg: f64,
        d_min_m: f64,
        d_max_m: f64,
        d_step_m: f64,
        coarse_step_deg: f64,
        fine_step_deg: f64,
        inlier_band_m: f64,
        min_inliers: u32,
        min_inlier_fraction: f64,
        /// Not ground when more points lie well under the plane than this times its inliers.
        max_below_ratio: f64,
        /// Stereo's focal length times baseline [px m] (0: unknown, the band stays fixed) and
        /// its disparity noise [px]: the band widens with the depth noise they give.
        fb_px_m: f64,
        disparity_sigma_px: f64,
        use_prior: bool,
        prior_normal_x: f64,
        prior_normal_y: f64,
        prior_normal_z: f64,
        prior_d: f64,
        prior_radius_deg: f64,
        prior_d_window_m: f64,
    }

    /// A plane n·p + d = 0 with unit n towards the sensor side, and its support.
    #[derive(Debug, Clone, Default)]
    struct PlaneFit {
        found: bool,
        normal_x: f64,
        normal_y: f64,
        normal_z: f64,
        d: f64,
        inliers: u32,
        votes: u32,
        /// Points searched (after voxel downsampling).
        points: u32,
        /// Points well under the plane (searched points, as `inliers`).
        below: u32,
        /// The plane's tilt from the expected normal [deg].
        tilt_deg: f64,
        /// Why it is not ground (0: it is; see `GroundRejection`).
        reason: u8,
        used_prior: bool,
    }

    struct PcdCloud {
        width: u32,
        height: u32,
        /// x y z per point (NaN where the sensor had none); empty if the file has no x/y/z.
        xyz: Vec<f32>,
        /// r g b per point; empty if the file has no colour.
        rgb: Vec<u8>,
    }

    /// OpenCV StereoBM / StereoSGBM settings.
    #[derive(Debug, Clone)]
    struct SgbmParams {
        min_disparity: i32,
        /// Multiple of 16.
        num_disparities: i32,
        /// Odd matching block size [px].
        block_size: i32,
        uniqueness_ratio: i32,
        speckle_window_size: i32,
        speckle_range: i32,
        /// Plain block matching (cv::StereoBM) instead of SGBM.
        block_matching: bool,
        /// OpenCV's threads (process-wide; 0: every core).
        threads: i32,
        /// Block matching's clamp of the prefiltered image (1..=63).
        prefilter_cap: i32,
        /// Block matching's least texture in a window.
        texture_threshold: i32,
        /// Semi-global matching's penalties for a disparity change of 1 and of more between
        /// neighbours, per pixel of the block (× block_size²).
        p1_per_px: i32,
        p2_per_px: i32,
    }

    /// A pixel rectangle (OpenCV's `cv::Rect`).
    #[derive(Debug, Clone, Copy, PartialEq, Eq)]
    struct DisparityRect {
        x: i32,
        y: i32,
        width: i32,
        height: i32,
    }

    unsafe extern "C++" {
        include!("stereo_sgbm.h");
        fn opencv_disparity(
            left: &[u8],
            right: &[u8],
            width: u32,
            height: u32,
            params: &SgbmParams,
            disparity16: &mut [i16],
        ) -> Result<()>;
        fn filter_speckles(
            disparity16: &mut [i16],
            width: u32,
            height: u32,
            new_value: i16,
            max_speckle_size: i32,
            max_diff: i32,
        ) -> Result<()>;
        fn valid_disparity_rect(
            width: u32,
            height: u32,
            min_disparity: i32,
            num_disparities: i32,
            block_size: i32,
        ) -> DisparityRect;
    }

    unsafe extern "C++" {
        include!("ground_plane.h");
        fn hough_ground_plane(xyz: &[f32], params: &HoughParams) -> PlaneFit;
        fn ransac_ground_plane(xyz: &[f32], params: &HoughParams, max_iterations: i32) -> PlaneFit;
        fn load_pcd(path: &str) -> Result<PcdCloud>;
    }
}
