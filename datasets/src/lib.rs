//! Data loaders, the synthetic world, corruptions and metrics (filled by the datasets issue).
