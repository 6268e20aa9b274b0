//! Pairing colour and depth frames by stamp, keeping up instead of queueing.
//!
//! Like message_filters' approximate-time policy, a colour and a depth frame belong together
//! when their stamps differ by at most `slop` seconds (the RealSense publishes both streams at
//! 30 fps; with `enable_sync` their stamps are equal, without it they differ by up to half a
//! frame). Unlike a queueing synchroniser, [`Pairer::take`] hands out only the newest complete
//! pair: everything older is dropped and counted, so a runtime slower than the camera skips
//! frames and never falls behind.

use std::collections::VecDeque;

/// Frames waiting to be paired, newest last.
#[derive(Debug)]
pub struct Pairer<C, D> {
    colour: VecDeque<(f64, C)>,
    depth: VecDeque<(f64, D)>,
    slop: f64,
    keep: usize,
    /// Frames (colour or depth) that were superseded or never found a partner.
    pub dropped: u64,
}

impl<C, D> Pairer<C, D> {
    /// `slop` in seconds; `keep` frames of each stream are held while waiting for a partner.
    pub fn new(slop: f64, keep: usize) -> Self {
        Pairer { colour: VecDeque::new(), depth: VecDeque::new(), slop, keep: keep.max(1), dropped: 0 }
    }

    fn push<T>(queue: &mut VecDeque<(f64, T)>, keep: usize, dropped: &mut u64, stamp: f64, item: T) {
        // A frame older than one already held arrived late (or the bag looped): keep order.
        if queue.back().is_some_and(|(s, _)| *s > stamp) {
            queue.clear();
            *dropped += 1;
        }
        queue.push_back((stamp, item));
        while queue.len() > keep {
            queue.pop_front();
            *dropped += 1;
        }
    }

    pub fn push_colour(&mut self, stamp: f64, frame: C) {
        Self::push(&mut self.colour, self.keep, &mut self.dropped, stamp, frame);
    }

    pub fn push_depth(&mut self, stamp: f64, frame: D) {
        Self::push(&mut self.depth, self.keep, &mut self.dropped, stamp, frame);
    }

    /// Frames held, colour and depth.
    pub fn pending(&self) -> (usize, usize) {
        (self.colour.len(), self.depth.len())
    }

    /// The newest colour frame with a depth frame within the slop (the closest one), removing
    /// it and everything older from both streams. Returns the colour stamp and the pair.
    pub fn take(&mut self) -> Option<(f64, C, D)> {
        let (ci, di) = self.colour.iter().enumerate().rev().find_map(|(ci, (cs, _))| {
            let di = self
                .depth
                .iter()
                .enumerate()
                .filter(|(_, (ds, _))| (ds - cs).abs() <= self.slop)
                .min_by(|a, b| (a.1.0 - cs).abs().total_cmp(&(b.1.0 - cs).abs()))?
                .0;
            Some((ci, di))
        })?;
        self.dropped += (ci + di) as u64;
        let (stamp, colour) = self.colour.drain(..=ci).next_back().expect("ci is in range");
        let (_, depth) = self.depth.drain(..=di).next_back().expect("di is in range");
        Some((stamp, colour, depth))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pairs_within_the_slop_and_keeps_only_the_newest() {
        let mut p = Pairer::new(0.01, 8);
        for i in 0..5 {
            let t = i as f64 / 30.0;
            p.push_colour(t, i);
            p.push_depth(t + 0.004, i * 10); // a depth stamp 4 ms later
        }
        // The runtime was busy: only the newest pair comes out; 4 + 4 frames are dropped.
        assert_eq!(p.take(), Some((4.0 / 30.0, 4, 40)));
        assert_eq!(p.dropped, 8);
        assert_eq!(p.take(), None);
        assert_eq!(p.pending(), (0, 0));
    }

    #[test]
    fn waits_for_the_partner_and_refuses_pairs_beyond_the_slop() {
        let mut p = Pairer::new(0.01, 8);
        p.push_colour(1.0, "c1");
        assert_eq!(p.take(), None);
        p.push_depth(1.02, "d-late"); // 20 ms off: not a pair
        assert_eq!(p.take(), None);
        p.push_depth(1.005, "d1");
        // A depth frame older than one held resets the depth queue, then pairs.
        assert_eq!(p.take(), Some((1.0, "c1", "d1")));
        // The colour frame newest with a partner wins over a newer unpaired one.
        p.push_colour(2.0, "c2");
        p.push_colour(2.033, "c3");
        p.push_depth(2.001, "d2");
        assert_eq!(p.take(), Some((2.0, "c2", "d2")));
        assert_eq!(p.pending(), (1, 0));
    }

    #[test]
    fn the_closest_depth_is_chosen_and_the_queue_is_bounded() {
        let mut p = Pairer::new(0.02, 3);
        p.push_colour(5.0, 0);
        for (i, t) in [4.985, 4.995, 5.012].into_iter().enumerate() {
            p.push_depth(t, i);
        }
        assert_eq!(p.take(), Some((5.0, 0, 1)));
        for i in 0..10 {
            p.push_colour(10.0 + i as f64, i);
        }
        assert_eq!(p.pending().0, 3);
    }
}
