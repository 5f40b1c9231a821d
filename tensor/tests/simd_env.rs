//! `ULVIO_SIMD` caps the kernels' level for the process when nothing set it before, and level
//! names parse both ways. Its own test binary: the variable is read once per process.

use tensor::simd::{detected_level, env_cap, level, set_max_level, Level, ENV_VAR};

#[test]
fn the_environment_caps_the_level_and_names_parse() {
    std::env::set_var(ENV_VAR, "Baseline");
    assert_eq!(env_cap(), Ok(Some(Level::Baseline)));
    assert_eq!(level(), Level::Baseline);
    // An explicit cap overrides the environment.
    set_max_level(None);
    assert_eq!(level(), detected_level());

    for l in Level::ALL {
        assert_eq!(l.to_string().parse::<Level>(), Ok(l));
    }
    assert_eq!(" AVX2 ".parse::<Level>(), Ok(Level::Avx2));
    let err = "sse9".parse::<Level>().unwrap_err();
    assert!(err.to_string().contains("\"sse9\""), "{err}");
    std::env::set_var(ENV_VAR, "sse9");
    assert!(env_cap().is_err());
    std::env::set_var(ENV_VAR, "");
    assert_eq!(env_cap(), Ok(None));
}
