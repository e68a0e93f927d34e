//! Per-stage timings in microseconds.

/// Wall time of every stage of one registration, in microseconds (0 when a stage did not run).
/// The names follow the registration's stages.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct StageTimings {
    /// Grid subsampling and radius neighbours (CPU).
    pub pyramid: u64,
    /// Host-to-device copies.
    pub upload: u64,
    /// KPConv encoder.
    pub encoder: u64,
    /// Coarse attention and Sinkhorn.
    pub coarse: u64,
    /// Coarse match selection (tau_c, tau_m).
    pub selection: u64,
    /// Decoder.
    pub decoder: u64,
    /// Patch gathering.
    pub patches: u64,
    /// Fine (density-adaptive) Sinkhorn.
    pub fine: u64,
    /// Correspondence extraction.
    pub extraction: u64,
    /// RANSAC or Kabsch (CPU).
    pub ransac: u64,
    /// The whole engine call.
    pub total: u64,
}

/// Stage names in field order, for logs, JSON and the status report.
pub const STAGE_NAMES: [&str; 11] = [
    "pyramid",
    "upload",
    "encoder",
    "coarse",
    "selection",
    "decoder",
    "patches",
    "fine",
    "extraction",
    "ransac",
    "total",
];

impl StageTimings {
    /// The values in the order of [`STAGE_NAMES`].
    ///
    /// ```
    /// use cofinet_vocab::StageTimings;
    /// let t = StageTimings { total: 7, ..Default::default() };
    /// assert_eq!(t.as_array()[10], 7);
    /// ```
    pub fn as_array(&self) -> [u64; 11] {
        [
            self.pyramid,
            self.upload,
            self.encoder,
            self.coarse,
            self.selection,
            self.decoder,
            self.patches,
            self.fine,
            self.extraction,
            self.ransac,
            self.total,
        ]
    }

    /// The values of [`as_array`](Self::as_array) back as timings.
    ///
    /// ```
    /// use cofinet_vocab::StageTimings;
    /// let t = StageTimings { encoder: 3, total: 7, ..Default::default() };
    /// assert_eq!(StageTimings::from_array(t.as_array()), t);
    /// ```
    pub fn from_array(us: [u64; 11]) -> Self {
        let [pyramid, upload, encoder, coarse, selection, decoder, patches, fine, extraction, ransac, total] = us;
        Self { pyramid, upload, encoder, coarse, selection, decoder, patches, fine, extraction, ransac, total }
    }

    /// The network's stages on the device, upload to extraction.
    ///
    /// ```
    /// use cofinet_vocab::StageTimings;
    /// let t = StageTimings { pyramid: 5, encoder: 2, fine: 3, ransac: 7, ..Default::default() };
    /// assert_eq!(t.network(), 5);
    /// ```
    pub fn network(&self) -> u64 {
        self.upload
            + self.encoder
            + self.coarse
            + self.selection
            + self.decoder
            + self.patches
            + self.fine
            + self.extraction
    }

    /// `(name, microseconds)` pairs in field order.
    pub fn named(&self) -> impl Iterator<Item = (&'static str, u64)> {
        STAGE_NAMES.into_iter().zip(self.as_array())
    }
}
