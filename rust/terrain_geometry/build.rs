// Builds cpp/ground_plane.cc (PCL) behind the cxx bridge in src/bridge.rs.
fn main() {
    let cpp = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../cpp");
    cxx_build::bridge("src/bridge.rs")
        .file(cpp.join("ground_plane.cc"))
        .file(cpp.join("stereo_sgbm.cc"))
        .include(&cpp)
        .include("/usr/include/pcl-1.13")
        .include("/usr/include/eigen3")
        .include("/usr/include/opencv4")
        .std("c++17")
        .opt_level(2)
        .flag_if_supported("-Wno-deprecated-declarations")
        .flag_if_supported("-Wno-unused-parameter")
        .compile("terrain_geometry_cpp");
    for lib in [
        "pcl_common",
        "pcl_filters",
        "pcl_sample_consensus",
        "pcl_segmentation",
        "pcl_io",
        "pcl_search",
        "pcl_kdtree",
        "pcl_octree",
        "opencv_core",
        "opencv_calib3d",
    ] {
        println!("cargo:rustc-link-lib={lib}");
    }
    println!("cargo:rerun-if-changed=src/bridge.rs");
    for f in ["ground_plane.h", "ground_plane.cc", "stereo_sgbm.h", "stereo_sgbm.cc"] {
        println!("cargo:rerun-if-changed={}", cpp.join(f).display());
    }
}
