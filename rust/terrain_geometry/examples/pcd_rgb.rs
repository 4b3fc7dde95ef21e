//! Writes the colour of an organized .pcd as a PNG: `pcd_rgb IN.pcd OUT.png`.
fn main() {
    let mut a = std::env::args().skip(1);
    let (input, output) = (a.next().expect("IN.pcd"), a.next().expect("OUT.png"));
    let p = terrain_geometry::pcd::Pcd::load(std::path::Path::new(&input)).unwrap();
    image::RgbImage::from_raw(p.width, p.height, p.rgb).expect("colour PCD").save(output).unwrap();
}
