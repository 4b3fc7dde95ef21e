//! Training samples from stroke masks (mask value = class id, 0 = unlabelled): every stroked
//! pixel gives its descriptor (the backbone's feature there, bilinearly interpolated, and for
//! the regions recipe its segment's colour and its row); with the regions recipe each stroke
//! also grows into the segments it lies in, each segment stroked by one class alone giving
//! that segment's descriptor, so a few strokes teach whole surfaces up to their edges.

use crate::frame::FrameFeatures;
use crate::recipe::Recipe;

#[derive(Debug, Clone, Default, PartialEq)]
pub struct Samples {
    pub dim: usize,
    /// n × dim, row-major.
    pub features: Vec<f32>,
    pub labels: Vec<u8>,
    /// The recipe of the frames the samples come from (`None` before the first).
    pub recipe: Option<Recipe>,
    /// Every segment of those frames, stroked or not: (count, Σ x, Σ x²) per descriptor value.
    /// The head standardises on the frames' spread: a few strokes see too little of it.
    pub context: Option<(f64, Vec<f64>, Vec<f64>)>,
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

    fn check(&mut self, dim: usize, recipe: Recipe) {
        if self.dim == 0 {
            self.dim = dim;
        }
        assert_eq!(self.dim, dim, "samples from different backbones");
        let r = self.recipe.get_or_insert_with(|| recipe.clone());
        assert_eq!(*r, recipe, "samples from frames described by different recipes");
    }

    /// Adds the stroked pixels of one frame (`mask` is its width × height class ids, 0 none):
    /// at most `max_per_class` pixels per class, evenly spread over the strokes; then, for the
    /// regions recipe, the segments the strokes grow into.
    pub fn add_frame(&mut self, frame: &FrameFeatures, mask: &[u8], max_per_class: usize) {
        self.check(frame.dim(), frame.recipe());
        let width = frame.width;
        let mut by_class: std::collections::BTreeMap<u8, Vec<usize>> = Default::default();
        for (k, &c) in mask.iter().enumerate() {
            if c != 0 {
                by_class.entry(c).or_default().push(k);
            }
        }
        let mut f = Vec::new();
        for (&class, pixels) in &by_class {
            let step = (pixels.len() as f64 / max_per_class.max(1) as f64).max(1.0);
            let mut t = 0.0;
            while (t as usize) < pixels.len() {
                let k = pixels[t as usize];
                frame.pixel_descriptor(k % width, k / width, &mut f);
                self.features.extend_from_slice(&f);
                self.labels.push(class);
                t += step;
            }
        }
        let Some(regions) = &frame.regions else { return };
        // The class each segment is stroked with: Some(c), or None when two classes meet in it.
        let mut stroked: Vec<Option<Option<u8>>> = vec![None; regions.count()];
        for (&class, pixels) in &by_class {
            for &k in pixels {
                let s = regions.superpixels.at(k % width, k / width) as usize;
                stroked[s] = match stroked[s] {
                    None => Some(Some(class)),
                    Some(Some(c)) if c == class => Some(Some(c)),
                    _ => Some(None),
                };
            }
        }
        for (s, c) in stroked.iter().enumerate() {
            if let Some(Some(class)) = c {
                self.features.extend_from_slice(regions.descriptor(s));
                self.labels.push(*class);
            }
        }
        let spread = regions.recipe.spread_confidence;
        if spread < 1.0 && by_class.len() > 1 {
            let classes: Vec<u8> = by_class.keys().copied().collect();
            let seeds: Vec<Option<usize>> =
                stroked.iter().map(|c| c.flatten().and_then(|c| classes.iter().position(|&x| x == c))).collect();
            let p = crate::smooth::propagate(
                regions,
                &seeds,
                classes.len(),
                regions.recipe.smoothing_colour,
                regions.recipe.feature_scale,
            );
            for s in 0..regions.count() {
                if seeds[s].is_some() {
                    continue;
                }
                let row = &p[s * classes.len()..(s + 1) * classes.len()];
                let (best, &conf) = row.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1)).unwrap();
                if conf >= spread {
                    self.features.extend_from_slice(regions.descriptor(s));
                    self.labels.push(classes[best]);
                }
            }
        }
        let (n, sum, sq) = self.context.get_or_insert_with(|| (0.0, vec![0.0; regions.dim], vec![0.0; regions.dim]));
        for s in 0..regions.count() {
            for (j, &v) in regions.descriptor(s).iter().enumerate() {
                sum[j] += v as f64;
                sq[j] += (v as f64) * (v as f64);
            }
        }
        *n += regions.count() as f64;
    }

    /// Mean and spread of every segment of the frames added (the head's standardisation).
    pub fn context_moments(&self) -> Option<(Vec<f32>, Vec<f32>)> {
        let (n, sum, sq) = self.context.as_ref().filter(|c| c.0 > 1.0)?;
        let mean: Vec<f64> = sum.iter().map(|s| s / n).collect();
        let std = sq.iter().zip(&mean).map(|(q, m)| ((q / n - m * m).max(0.0).sqrt()) as f32).collect();
        Some((mean.iter().map(|&m| m as f32).collect(), std))
    }

    /// Appends another sample set (e.g. self-labels under human strokes).
    pub fn extend(&mut self, other: &Samples) {
        if self.dim == 0 {
            self.dim = other.dim;
        }
        assert_eq!(self.dim, other.dim);
        if let Some(r) = &other.recipe {
            let mine = self.recipe.get_or_insert_with(|| r.clone());
            assert_eq!(mine, r, "samples from frames described by different recipes");
        }
        self.features.extend_from_slice(&other.features);
        self.labels.extend_from_slice(&other.labels);
        if let Some((n, sum, sq)) = &other.context {
            let (mn, msum, msq) = self.context.get_or_insert_with(|| (0.0, vec![0.0; sum.len()], vec![0.0; sq.len()]));
            *mn += n;
            msum.iter_mut().zip(sum).for_each(|(a, b)| *a += b);
            msq.iter_mut().zip(sq).for_each(|(a, b)| *a += b);
        }
    }

    /// An evenly thinned subset: every `step`-th sample (context and recipe kept).
    pub fn every(&self, step: usize) -> Samples {
        let mut sub =
            Samples { dim: self.dim, recipe: self.recipe.clone(), context: self.context.clone(), ..Default::default() };
        for r in (0..self.len()).step_by(step.max(1)) {
            sub.features.extend_from_slice(self.row(r));
            sub.labels.push(self.labels[r]);
        }
        sub
    }
}
