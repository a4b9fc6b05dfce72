//! SwiftShader beside lavapipe: the headline scene drawn by a second software Vulkan driver.
//!
//! Takes: the headline scene's name and size, the timed run count. Produces: one line for
//! the report's notes (adapter, median render and readback), or `None` when no SwiftShader
//! ICD is found. lavapipe stays the headline and the only GPU row in the tables.
//!
//! The driver is selected by `VK_ICD_FILENAMES`, which the Vulkan loader reads when an
//! instance is created; setting it inside this process would race other threads (and
//! `set_var` is unsafe), so the measurement runs in a child process —
//! `specula render SCENE --backend wgpu --repeat N` with the variable set — and its stage
//! report is parsed. The ICD file is `SPECULA_SWIFTSHADER_ICD`, else
//! `.deps/swiftshader/vk_swiftshader_icd.json` of the checkout the binary was built from,
//! where `scripts/install-test-deps` unpacks Debian's chromium-common.

use std::path::{Path, PathBuf};
use std::process::Command;

/// The SwiftShader ICD file, if there is one.
pub fn icd() -> Option<PathBuf> {
    let p = std::env::var_os("SPECULA_SWIFTSHADER_ICD")
        .filter(|v| !v.is_empty())
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            Path::new(env!("CARGO_MANIFEST_DIR")).join(".deps/swiftshader/vk_swiftshader_icd.json")
        });
    p.is_file().then_some(p)
}

/// The value in milliseconds on the stage-report line whose first word is `key` (not the
/// `rendered …` headline, which also starts with "render").
fn ms_after(report: &str, key: &str) -> Option<f64> {
    let mut words = report
        .lines()
        .map(str::split_whitespace)
        .find(|w| w.clone().next() == Some(key))?;
    words.nth(1)?.parse().ok()
}

/// Render `scene` (a built-in name) at `width × height` on SwiftShader `runs` times in a
/// child process: `None` when no ICD is found, else the note's text (timings or the error).
pub fn measure(scene: &str, (width, height): (u32, u32), runs: usize) -> Option<String> {
    let icd = icd()?;
    let out = std::env::temp_dir().join(format!("specula-swiftshader-{}.png", std::process::id()));
    let exe = std::env::current_exe().ok()?;
    let run = Command::new(exe)
        .args(["render", scene, "--backend", "wgpu", "--shadows", "off"])
        .args([
            "--width",
            &width.to_string(),
            "--height",
            &height.to_string(),
        ])
        .args(["--repeat", &runs.max(1).to_string()])
        .arg("-o")
        .arg(&out)
        .env("VK_ICD_FILENAMES", &icd)
        .output();
    let _ = std::fs::remove_file(&out);
    let text = match run {
        Ok(o) if o.status.success() => String::from_utf8_lossy(&o.stdout).into_owned(),
        Ok(o) => {
            let err = String::from_utf8_lossy(&o.stderr);
            let last = err.lines().last().unwrap_or("no message");
            return Some(format!("SwiftShader ({}): failed: {last}", icd.display()));
        }
        Err(e) => return Some(format!("SwiftShader: cannot run specula: {e}")),
    };
    let adapter = text
        .lines()
        .find_map(|l| l.strip_prefix("adapter: "))
        .unwrap_or("?");
    match (ms_after(&text, "render"), ms_after(&text, "readback")) {
        (Some(r), Some(b)) => Some(format!(
            "SwiftShader ({adapter}): {scene} {width}x{height} {:.2} ms per frame (render {r:.2} + readback {b:.2}; medians of {runs}); lavapipe is the headline",
            r + b
        )),
        _ => Some(format!("SwiftShader ({adapter}): no timings in its report")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_the_stage_report() {
        let r = "adapter: x\nrendered 'spheres' 320x180 with wgpu: 1 triangles -> o.png\n  render     12.50 ms (submit + wait; median of 3 runs)\n  readback   3.25 ms (copy + map)\n";
        assert_eq!(ms_after(r, "render"), Some(12.5));
        assert_eq!(ms_after(r, "readback"), Some(3.25));
        assert_eq!(ms_after(r, "upload"), None);
    }
}
