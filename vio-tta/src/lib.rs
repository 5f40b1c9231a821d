//! Test-time adaptation: BN dictionary, ddf proxies, online update (filled by a later issue).
