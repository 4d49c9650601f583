//! The official Python MCAP reader (`mcap` 1.6 from PyPI), in a virtual environment of its own in
//! the machine's cache (made once, under a lock, so that parallel tests share it): a reader this
//! project did not write, run with its CRC checks on. [`python_with`] makes such environments for
//! other readers too (pymavlink).

use std::fs::File;
use std::path::{Path, PathBuf};
use std::process::Command;

use serde_json::Value;

/// What the reader prints: per topic its message count, the metadata records (name -> keys and
/// values), the attachments (name -> text), and the frame count of every `frame` message (from
/// its CDR bytes: a 4-byte header, `time_us`, `instance`, `frame_count`).
const SCRIPT: &str = r#"
import json, struct, sys
from mcap.reader import make_reader
out = {"topics": {}, "metadata": {}, "attachments": {}, "frames": []}
with open(sys.argv[1], "rb") as f:
    reader = make_reader(f, validate_crcs=True)
    summary = reader.get_summary()
    if summary is None:
        sys.exit("no summary: the file has no index")
    out["messages"] = summary.statistics.message_count
    for schema, channel, message in reader.iter_messages():
        out["topics"][channel.topic] = out["topics"].get(channel.topic, 0) + 1
        if channel.topic.endswith("/frame"):
            out["frames"].append(struct.unpack_from("<QII", message.data, 4)[2])
    for m in reader.iter_metadata():
        out["metadata"][m.name] = dict(m.metadata)
    for a in reader.iter_attachments():
        out["attachments"][a.name] = a.data.decode()
print(json.dumps(out))
"#;

/// The virtual environment's python, made if need be.
fn python() -> PathBuf {
    python_with("python-mcap", "mcap==1.6.0")
}

/// The python of a virtual environment `name` in the machine's cache with `requirement`
/// installed from PyPI, made once, under a lock, so that parallel tests share it.
pub fn python_with(name: &str, requirement: &str) -> PathBuf {
    let home = std::env::var_os("HOME").map_or_else(|| PathBuf::from("/tmp"), PathBuf::from);
    let dir = home.join(".cache/sitl-observer").join(name);
    std::fs::create_dir_all(&dir).expect("the cache directory");
    let lock = File::create(dir.join(".lock")).expect("the cache's lock");
    lock.lock().expect("the cache's lock");
    let python = dir.join("venv/bin/python");
    let ready = dir.join("venv/.ready");
    if !ready.exists() {
        let venv = Command::new("python3")
            .args(["-m", "venv"])
            .arg(dir.join("venv"))
            .status()
            .expect("python3 (.ci/run installs python3-venv)");
        assert!(venv.success(), "python3 -m venv failed");
        let pip = Command::new(&python)
            .args(["-m", "pip", "install", "-q", requirement])
            .status()
            .expect("pip");
        assert!(pip.success(), "pip install {requirement} failed");
        std::fs::write(&ready, "").expect("the venv's mark");
    }
    python
}

/// Reads `file` with the official reader, its CRCs checked: what it found, or what it said.
pub fn read(file: &Path) -> Result<Value, String> {
    let out = Command::new(python())
        .args(["-c", SCRIPT])
        .arg(file)
        .output()
        .expect("the reader runs");
    if out.status.success() {
        Ok(serde_json::from_slice(&out.stdout).expect("the reader's JSON"))
    } else {
        Err(String::from_utf8_lossy(&out.stderr).into_owned())
    }
}
