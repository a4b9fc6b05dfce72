//! Fuzz the TOML scene parser: any bytes must give a scene or one error line, never a
//! panic. Relative paths resolve against a directory that does not exist, so the fuzzer
//! exercises the parser and validation, not the file system.
#![no_main]

use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        let r = specula::internals::scene::file::parse_str(text, Path::new("fuzz.toml"), Path::new("/nonexistent-fuzz-dir"), "fuzz");
        if let Err(e) = r {
            assert!(!e.to_string().contains('\n'), "multi-line error: {e}");
        }
    }
});
