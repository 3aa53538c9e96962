//! MCAP files of a run: the Foxglove SDK's writer (zstd chunks), the [`Channels`], and the
//! daemon's URDF and config as attachments.

use crate::channels::{Channels, Description, ScopeError};
use foxglove::{Context, McapAttachment, McapCompression, McapWriteOptions, McapWriterHandle};
use std::borrow::Cow;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;
use std::sync::Arc;

/// An MCAP file being written.
pub struct Recording {
    /// The channels; log ticks, telemetry and orders through them.
    pub channels: Channels,
    handle: Option<McapWriterHandle<BufWriter<File>>>,
    // The context the channels and the writer share; dropped last.
    _ctx: Arc<Context>,
    descriptions: u64,
}

impl std::fmt::Debug for Recording {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Recording").field("channels", &self.channels).finish_non_exhaustive()
    }
}

impl Recording {
    /// Creates `path` (it must not exist) with the 3D channels at `visual_hz`.
    pub fn create(path: &Path, visual_hz: f64) -> Result<Self, ScopeError> {
        let ctx = Context::new();
        let options = McapWriteOptions::new()
            .compression(Some(McapCompression::Zstd))
            .profile("tactus")
            .library(concat!("tactus ", env!("CARGO_PKG_VERSION")));
        let handle = ctx.mcap_writer_with_options(options).create_new_buffered_file(path)?;
        let channels = Channels::new(&ctx, visual_hz)?;
        Ok(Recording { channels, handle: Some(handle), _ctx: ctx, descriptions: 0 })
    }

    /// Logs the daemon's description, and attaches its URDF and config file (each
    /// description: a reload's config is attached beside the first).
    pub fn describe(&mut self, text: &str, log_time: u64) -> Result<Description, ScopeError> {
        let d = self.channels.describe(text, log_time)?;
        if let Some(handle) = &self.handle {
            let suffix = if self.descriptions == 0 { String::new() } else { format!(".{}", d.config_generation) };
            handle.attach(&McapAttachment {
                log_time,
                create_time: log_time,
                name: format!("config{suffix}.toml"),
                media_type: "application/toml".into(),
                data: Cow::Borrowed(d.config.as_bytes()),
            })?;
            if self.descriptions == 0 {
                let urdf_name = Path::new(&d.urdf_path)
                    .file_name()
                    .map_or("robot.urdf".into(), |n| n.to_string_lossy().into_owned());
                handle.attach(&McapAttachment {
                    log_time,
                    create_time: log_time,
                    name: urdf_name,
                    media_type: "application/xml".into(),
                    data: Cow::Borrowed(d.urdf.as_bytes()),
                })?;
                let metadata = BTreeMap::from([
                    ("instance".to_owned(), d.instance.clone()),
                    ("urdf_path".to_owned(), d.urdf_path.clone()),
                    ("base_link".to_owned(), d.base_link.clone()),
                    ("tip_link".to_owned(), d.tip_link.clone()),
                    ("dof".to_owned(), d.dof.to_string()),
                    ("period_s".to_owned(), d.period_s.to_string()),
                    ("schema".to_owned(), d.schema.to_string()),
                ]);
                handle.write_metadata("tactus", metadata)?;
            }
        }
        self.descriptions += 1;
        Ok(d)
    }

    /// Finishes the file (summary, index); also done on drop, without the error.
    pub fn close(mut self) -> Result<(), ScopeError> {
        if let Some(handle) = self.handle.take() {
            handle.close()?;
        }
        Ok(())
    }
}
