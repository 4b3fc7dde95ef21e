// Builds cpp/ground_plane.cc (PCL) behind the cxx bridge in src/bridge.rs.
fn main() {
    let cpp = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../cpp");
    // Header folders from pkg-config (PCL's version is in its folder name, and other distros
    // put OpenCV elsewhere); the libraries are named below, only those we call (PCL's .pc files
    // would also link OpenNI, HDF5 and MPI).
    let mut bridge = cxx_build::bridge("src/bridge.rs");
    bridge.file(cpp.join("ground_plane.cc")).file(cpp.join("stereo_sgbm.cc")).include(&cpp);
    for package in ["pcl_common", "eigen3", "opencv4"] {
        let found = pkg_config::Config::new().cargo_metadata(false).probe(package).unwrap_or_else(|e| {
            panic!("pkg-config cannot find {package} ({e}); scripts/setup.sh installs libpcl-dev and libopencv-dev")
        });
        for dir in found.include_paths {
            bridge.include(dir);
        }
        for dir in found.link_paths {
            println!("cargo:rustc-link-search=native={}", dir.display());
        }
    }
    bridge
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
