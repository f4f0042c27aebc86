//! Rendering: the CPU reference rasteriser ([`raster`]) and the frame stack that turns
//! one new 64x64 frame per step into the `[4, 64, 64]` observation ([`stack`]).

pub mod raster;
pub mod stack;

pub use raster::{FRAME_PIXELS, FRAME_SIDE, MAX_SHAPES, Scene, Shape, View, rasterize};
pub use stack::{RING_SLOTS, STACK, StackView};
