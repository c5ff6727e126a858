//! Work a step leaves out when the scene cannot use it. Every skip is exact: the result equals
//! the one without the skip (tested to 1e-6), only the time differs (`dmcf bench --skips`).

/// Which skips are on (all by default).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Skips {
    /// No boundary particles near the fluid → no obstacle convolution and no boundary search:
    /// a sum over no neighbours is the layer's bias.
    pub empty_boundary: bool,
    /// Gravity already along −y (or zero) → the rotation normalisation is the identity and the
    /// inputs and outputs are not rotated.
    pub identity_rotation: bool,
    /// Axes on which every point agrees (1D/2D scenes) are left out of the neighbour search.
    pub flat_axes: bool,
    /// Rows no output reads: the output layer reads level 0 within its radius r0 of the
    /// fluid, so the output layer and the last hierarchical layer's level 0 run on the fluid
    /// and the boundary particles within r0 of it only, and every earlier layer on the rows
    /// of each level that a later layer's convolutions reach from its own rows
    /// ([`crate::network::receptive`]): the far walls and coarse nodes drop out, each set
    /// where that drops at least a quarter of its level.
    pub unused_rows: bool,
}

impl Default for Skips {
    fn default() -> Self {
        Skips { empty_boundary: true, identity_rotation: true, flat_axes: true, unused_rows: true }
    }
}

impl Skips {
    /// Every skip off: the full work on every scene.
    pub fn none() -> Self {
        Skips { empty_boundary: false, identity_rotation: false, flat_axes: false, unused_rows: false }
    }

    /// Each skip alone turned off, with its name.
    pub fn each_off() -> Vec<(&'static str, Skips)> {
        vec![
            ("empty-boundary", Skips { empty_boundary: false, ..Skips::default() }),
            ("identity-rotation", Skips { identity_rotation: false, ..Skips::default() }),
            ("flat-axes", Skips { flat_axes: false, ..Skips::default() }),
            ("unused-rows", Skips { unused_rows: false, ..Skips::default() }),
        ]
    }
}
