//! A viewer of `tactus view` for `tactus soak --view`: a Foxglove WebSocket protocol client
//! on its own thread that subscribes to every channel advertised and counts what arrives,
//! so the soak measures the loop while the view serves a real client. (The protocol's
//! reference client, in JavaScript, is what the view's test uses.)

use std::net::TcpStream;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;
use tungstenite::client::IntoClientRequest;
use tungstenite::stream::MaybeTlsStream;
use tungstenite::Message;

/// What the viewer received.
#[derive(Debug, Default, Clone)]
pub struct ViewerReport {
    /// Channels advertised by the server.
    pub channels: usize,
    /// Message-data frames received.
    pub messages: u64,
    /// Their bytes.
    pub bytes: u64,
    /// Why it stopped early, if it did.
    pub failure: Option<String>,
}

/// A running viewer.
#[derive(Debug)]
pub struct Viewer {
    stop: Arc<AtomicBool>,
    thread: JoinHandle<ViewerReport>,
}

impl Viewer {
    /// Connects to `ws://127.0.0.1:port` and subscribes to everything, on its own thread.
    pub fn start(port: u16) -> Result<Viewer, String> {
        let stop = Arc::new(AtomicBool::new(false));
        let flag = stop.clone();
        let thread = std::thread::Builder::new()
            .name("soak-viewer".into())
            .spawn(move || {
                // The soak's view client is load beside the loop, not part of it: keep it
                // where `tactus view` keeps itself.
                crate::scope_cmd::keep_off_the_realtime_cpu();
                let mut report = ViewerReport::default();
                if let Err(e) = view(port, &flag, &mut report) {
                    report.failure = Some(e);
                }
                report
            })
            .map_err(|e| format!("cannot start the viewer thread: {e}"))?;
        Ok(Viewer { stop, thread })
    }

    /// Stops and reports.
    pub fn finish(self) -> ViewerReport {
        self.stop.store(true, Ordering::Relaxed);
        self.thread.join().unwrap_or_else(|_| ViewerReport {
            failure: Some("the viewer thread panicked".into()),
            ..Default::default()
        })
    }
}

fn view(port: u16, stop: &AtomicBool, report: &mut ViewerReport) -> Result<(), String> {
    let mut request = format!("ws://127.0.0.1:{port}").into_client_request().map_err(|e| e.to_string())?;
    // The SDK's name of the protocol (the same messages as `foxglove.websocket.v1`).
    request
        .headers_mut()
        .insert("Sec-WebSocket-Protocol", tungstenite::http::HeaderValue::from_static("foxglove.sdk.v1"));
    let (mut ws, _) = tungstenite::connect(request).map_err(|e| format!("connecting to the view: {e}"))?;
    if let MaybeTlsStream::Plain(s) = ws.get_mut() {
        let _ = TcpStream::set_read_timeout(s, Some(Duration::from_millis(50)));
    }
    let mut next_subscription = 1u64;
    while !stop.load(Ordering::Relaxed) {
        match ws.read() {
            Ok(Message::Text(text)) => {
                let v: serde_json::Value = serde_json::from_str(text.as_str()).map_err(|e| e.to_string())?;
                if v["op"] == "advertise" {
                    let channels = v["channels"].as_array().cloned().unwrap_or_default();
                    report.channels += channels.len();
                    let subscriptions: Vec<serde_json::Value> = channels
                        .iter()
                        .map(|c| {
                            next_subscription += 1;
                            serde_json::json!({ "id": next_subscription, "channelId": c["id"] })
                        })
                        .collect();
                    let subscribe = serde_json::json!({ "op": "subscribe", "subscriptions": subscriptions });
                    ws.send(Message::text(subscribe.to_string())).map_err(|e| e.to_string())?;
                }
            }
            Ok(Message::Binary(data)) => {
                // Opcode 1: message data.
                if data.first() == Some(&1) {
                    report.messages += 1;
                    report.bytes += data.len() as u64;
                }
            }
            Ok(_) => {}
            Err(tungstenite::Error::Io(e))
                if matches!(e.kind(), std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut) => {}
            Err(e) => return Err(format!("the view's connection: {e}")),
        }
    }
    let _ = ws.close(None);
    Ok(())
}
