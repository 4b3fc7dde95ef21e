//! Training samples from stroke masks: every stroked pixel (mask value = class id, 0 =
//! unlabelled) gives the backbone's feature at that pixel, bilinearly interpolated.

use terrain_features::backbone::FeatureGrid;

#[derive(Debug, Clone, Default, PartialEq)]
pub struct Samples {
    pub dim: usize,
    /// n × dim, row-major.
    pub features: Vec<f32>,
    pub labels: Vec<u8>,
}

impl Samples {
    pub fn len(&self) -> usize {
        self.labels.len()
    }
    pub fn is_empty(&self) -> bool {
        self.labels.is_empty()
    }
    pub fn row(&self, i: usize) -> &[f32] {
        &self.features[i * self.dim..(i + 1) * self.dim]
    }

    /// Adds the stroked pixels of one frame. `mask` is width × height class ids (0 = none);
    /// at most `max_per_class` pixels per class are taken, evenly spread over the strokes.
    pub fn add_frame(&mut self, grid: &FeatureGrid, mask: &[u8], width: usize, max_per_class: usize) {
        if self.dim == 0 {
            self.dim = grid.dim;
        }
        assert_eq!(self.dim, grid.dim, "samples from different backbones");
        let mut by_class: std::collections::BTreeMap<u8, Vec<usize>> = Default::default();
        for (k, &c) in mask.iter().enumerate() {
            if c != 0 {
                by_class.entry(c).or_default().push(k);
            }
        }
        let mut f = Vec::new();
        for (class, pixels) in by_class {
            let step = (pixels.len() as f64 / max_per_class.max(1) as f64).max(1.0);
            let mut t = 0.0;
            while (t as usize) < pixels.len() {
                let k = pixels[t as usize];
                grid.at_pixel((k % width) as f32, (k / width) as f32, &mut f);
                self.features.extend_from_slice(&f);
                self.labels.push(class);
                t += step;
            }
        }
    }

    /// Appends another sample set (e.g. self-labels under human strokes).
    pub fn extend(&mut self, other: &Samples) {
        if self.dim == 0 {
            self.dim = other.dim;
        }
        assert_eq!(self.dim, other.dim);
        self.features.extend_from_slice(&other.features);
        self.labels.extend_from_slice(&other.labels);
    }
}
