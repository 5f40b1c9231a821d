//! The UL-VIO network, its weights and training (filled by the vio-model issue).
