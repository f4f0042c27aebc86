//! The 4-frame stack, stored as a ring of [`RING_SLOTS`] frames per instance.
//!
//! Each step writes exactly one new 64x64 frame (4 KiB) instead of shifting a 16 KiB stack.
//! A ring position is packed in one `u32` (so the GPU keeps it in the same word):
//! bits 0-3 `head` (slot of the newest frame), bits 4-7 `len` (real frames in the current
//! stack, 1..=4), bits 8-11 `final_len` (the `len` of the stack that the last finished
//! episode ended with).
//!
//! The observation, oldest first, is frame `j` = the frame of age `3 - j`. Ages past the
//! episode's start are *padded by repeating the first frame*, as Gymnasium's `FrameStack`
//! does after a reset. Padding is resolved when the stack is read, never copied.
//!
//! There are five slots, not four, so that when an instance finishes, its final stack (the
//! terminal frame and the three before it) is still intact after the reset frame has been
//! written: the reset frame goes into the one slot that the final stack does not use. The
//! final stack stays readable until the instance's next step.

use super::raster::FRAME_PIXELS;

/// Frames in an observation.
pub const STACK: usize = 4;
/// Frames kept per instance.
pub const RING_SLOTS: usize = STACK + 1;

/// A packed ring position (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct StackView(pub u32);

impl StackView {
    /// The ring after `reset`: the first frame is in slot 0.
    pub const START: StackView = StackView(1 << 4);

    #[inline(always)]
    pub fn head(self) -> u32 {
        self.0 & 0xF
    }
    #[inline(always)]
    #[allow(clippy::len_without_is_empty)]
    pub fn len(self) -> u32 {
        (self.0 >> 4) & 0xF
    }
    #[inline(always)]
    pub fn final_len(self) -> u32 {
        (self.0 >> 8) & 0xF
    }
    #[inline(always)]
    fn pack(head: u32, len: u32, final_len: u32) -> Self {
        StackView(head | (len << 4) | (final_len << 8))
    }

    /// Advance by one frame; the new frame goes into slot `head()` of the result.
    #[inline(always)]
    pub fn push(self) -> Self {
        Self::pack((self.head() + 1) % RING_SLOTS as u32, (self.len() + 1).min(STACK as u32), self.final_len())
    }

    /// Start a new episode after the terminal frame was pushed: remembers the finished
    /// stack's length; the reset frame goes into slot `head()` of the result.
    #[inline(always)]
    pub fn restart(self) -> Self {
        Self::pack((self.head() + 1) % RING_SLOTS as u32, 1, self.len())
    }

    /// The view of the stack that the last finished episode ended with.
    #[inline(always)]
    pub fn final_stack(self) -> Self {
        Self::pack((self.head() + RING_SLOTS as u32 - 1) % RING_SLOTS as u32, self.final_len().max(1), 0)
    }

    /// Ring slot of observation frame `j` (0 = oldest, 3 = newest).
    #[inline(always)]
    pub fn slot(self, j: usize) -> usize {
        let age = (STACK - 1 - j).min(self.len().max(1) as usize - 1);
        (self.head() as usize + RING_SLOTS - age) % RING_SLOTS
    }

    /// Copy the `[4, 64, 64]` observation out of one instance's ring (`RING_SLOTS` frames).
    #[inline]
    pub fn gather(self, ring: &[u8], out: &mut [u8]) {
        for j in 0..STACK {
            let s = self.slot(j) * FRAME_PIXELS;
            out[j * FRAME_PIXELS..(j + 1) * FRAME_PIXELS].copy_from_slice(&ring[s..s + FRAME_PIXELS]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn padding_repeats_the_first_frame() {
        let v = StackView::START;
        assert_eq!([v.slot(0), v.slot(1), v.slot(2), v.slot(3)], [0, 0, 0, 0]);
        let v = v.push();
        assert_eq!([v.slot(0), v.slot(1), v.slot(2), v.slot(3)], [0, 0, 0, 1]);
        let v = v.push().push().push();
        assert_eq!([v.slot(0), v.slot(1), v.slot(2), v.slot(3)], [1, 2, 3, 4]);
        let v = v.push();
        assert_eq!([v.slot(0), v.slot(1), v.slot(2), v.slot(3)], [2, 3, 4, 0]);
    }

    #[test]
    fn final_stack_survives_the_reset_frame() {
        let mut v = StackView::START;
        for _ in 0..7 {
            v = v.push();
        }
        let terminal = v.push();
        let before: Vec<usize> = (0..4).map(|j| terminal.slot(j)).collect();
        let restarted = terminal.restart();
        let fin = restarted.final_stack();
        let after: Vec<usize> = (0..4).map(|j| fin.slot(j)).collect();
        assert_eq!(before, after);
        assert!(!after.contains(&(restarted.head() as usize)));
        assert_eq!(restarted.len(), 1);
    }

    #[test]
    fn short_final_stack_keeps_its_padding() {
        let terminal = StackView::START.push();
        let fin = terminal.restart().final_stack();
        assert_eq!(fin.len(), 2);
        assert_eq!((0..4).map(|j| fin.slot(j)).collect::<Vec<_>>(), vec![0, 0, 0, 1]);
    }
}
