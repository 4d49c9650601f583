//! A headless Chromium driven over the Chrome DevTools Protocol, for tests that look at a web page
//! as a person would: open it, read what it shows, take a screenshot. The browser is Debian's
//! `chromium` (`CHROMIUM` names another); it runs with a profile of its own, and is killed with it.

use std::io::{BufRead, BufReader};
use std::net::TcpStream;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use base64::Engine as _;
use serde_json::{Value, json};
use tungstenite::stream::MaybeTlsStream;
use tungstenite::{Message, WebSocket};

use crate::Reaped;

/// A running browser and its DevTools connection.
pub struct Browser {
    socket: WebSocket<MaybeTlsStream<TcpStream>>,
    next_id: u64,
    _process: Reaped,
    _profile: tempfile::TempDir,
}

/// One open page (a DevTools target with its session).
#[derive(Debug, Clone)]
pub struct Page {
    session: String,
}

impl Browser {
    /// Starts the browser, headless, and connects to it.
    pub fn launch() -> Browser {
        let program = std::env::var("CHROMIUM").unwrap_or_else(|_| "/usr/bin/chromium".into());
        let profile = tempfile::tempdir().expect("a profile directory");
        let mut child = Reaped(
            Command::new(&program)
                .args([
                    "--headless",
                    "--no-sandbox",
                    "--disable-gpu",
                    "--disable-quic",
                    "--no-first-run",
                    "--disable-background-networking",
                    "--disable-component-update",
                    "--disable-sync",
                    "--disable-background-timer-throttling",
                    "--disable-renderer-backgrounding",
                    "--disable-backgrounding-occluded-windows",
                    "--remote-debugging-port=0",
                    "--window-size=1400,1000",
                ])
                .arg(format!("--user-data-dir={}", profile.path().display()))
                .arg("about:blank")
                .stdout(Stdio::null())
                .stderr(Stdio::piped())
                .spawn()
                .unwrap_or_else(|e| {
                    panic!("cannot start {program} (.ci/run installs Debian's chromium): {e}")
                }),
        );
        let stderr = child.0.stderr.take().expect("piped");
        let mut lines = BufReader::new(stderr).lines();
        let url = loop {
            let line = lines
                .next()
                .expect("chromium stopped before it listened")
                .expect("chromium's stderr");
            if let Some(at) = line.find("ws://") {
                break line[at..].trim().to_owned();
            }
        };
        std::thread::spawn(move || lines.for_each(drop));
        let (socket, _) = tungstenite::connect(&url).expect("the DevTools socket");
        Browser {
            socket,
            next_id: 0,
            _process: child,
            _profile: profile,
        }
    }

    /// Calls `method` (in `page`'s session, or the browser's) and returns its result; panics on
    /// a protocol error.
    pub fn call(&mut self, page: Option<&Page>, method: &str, params: Value) -> Value {
        self.next_id += 1;
        let id = self.next_id;
        let mut message = json!({"id": id, "method": method, "params": params});
        if let Some(p) = page {
            message["sessionId"] = json!(p.session);
        }
        self.socket
            .send(Message::text(message.to_string()))
            .expect("a DevTools command");
        loop {
            let reply = match self.socket.read().expect("a DevTools reply") {
                Message::Text(text) => serde_json::from_str::<Value>(&text).expect("JSON"),
                _ => continue,
            };
            if reply["id"] == json!(id) {
                if let Some(error) = reply.get("error") {
                    panic!("{method} failed: {error}");
                }
                return reply["result"].clone();
            }
        }
    }

    /// Opens `url` in a new page of `width` x `height` CSS pixels.
    pub fn open(&mut self, url: &str, width: u32, height: u32) -> Page {
        let target = self.call(None, "Target.createTarget", json!({"url": "about:blank"}));
        let attached = self.call(
            None,
            "Target.attachToTarget",
            json!({"targetId": target["targetId"], "flatten": true}),
        );
        let page = Page {
            session: attached["sessionId"]
                .as_str()
                .expect("a session")
                .to_owned(),
        };
        self.call(
            Some(&page),
            "Emulation.setDeviceMetricsOverride",
            json!({"width": width, "height": height, "deviceScaleFactor": 1, "mobile": false}),
        );
        self.call(Some(&page), "Page.navigate", json!({"url": url}));
        page
    }

    /// The value of the JavaScript expression `expression` in `page` (a promise is awaited).
    pub fn evaluate(&mut self, page: &Page, expression: &str) -> Value {
        let result = self.call(
            Some(page),
            "Runtime.evaluate",
            json!({"expression": expression, "returnByValue": true, "awaitPromise": true}),
        );
        if let Some(exception) = result.get("exceptionDetails") {
            panic!("{expression} threw: {exception}");
        }
        result["result"]["value"].clone()
    }

    /// Waits up to `timeout` for `expression` to be truthy in `page`; returns its last value and
    /// whether it became truthy.
    pub fn wait_for(&mut self, page: &Page, expression: &str, timeout: Duration) -> (Value, bool) {
        let until = Instant::now() + timeout;
        loop {
            let v = self.evaluate(
                page,
                &format!(
                    "(() => {{ try {{ return {expression}; }} catch (e) {{ return null; }} }})()"
                ),
            );
            let truthy =
                !matches!(v, Value::Null | Value::Bool(false)) && v != json!(0) && v != json!("");
            if truthy || Instant::now() >= until {
                return (v, truthy);
            }
            std::thread::sleep(Duration::from_millis(100));
        }
    }

    /// The text the element of id `id` shows in `page` (empty if there is none).
    pub fn text(&mut self, page: &Page, id: &str) -> String {
        let v = self.evaluate(
            page,
            &format!("document.getElementById('{id}').textContent"),
        );
        v.as_str().unwrap_or_default().to_owned()
    }

    /// The count of frames the dashboard's header shows in `page`.
    pub fn dashboard_frames(&mut self, page: &Page) -> u64 {
        let counts = self.text(page, "counts");
        counts
            .strip_prefix("frames ")
            .and_then(|s| s.split(',').next())
            .and_then(|n| n.parse().ok())
            .unwrap_or_else(|| panic!("no frames count in {counts:?}"))
    }

    /// Saves a PNG screenshot of `page` to `path`.
    pub fn screenshot(&mut self, page: &Page, path: &Path) {
        let shot = self.call(
            Some(page),
            "Page.captureScreenshot",
            json!({"format": "png"}),
        );
        let png = base64::engine::general_purpose::STANDARD
            .decode(shot["data"].as_str().expect("image data"))
            .expect("base64");
        std::fs::write(path, png).expect("the screenshot is written");
    }
}
