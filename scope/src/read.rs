//! Reading an MCAP file back with the `mcap` crate's reader (what any tool without Tactus
//! would use): messages with their channel and schema, attachments and metadata.

use std::collections::BTreeMap;
use std::path::Path;

/// One message, owned.
#[derive(Debug, Clone)]
pub struct Message {
    /// Channel topic.
    pub topic: String,
    /// Schema name (`tactus.Tick`, `foxglove.FrameTransforms`, ...); empty without one.
    pub schema_name: String,
    /// Schema encoding (`jsonschema`, `protobuf`).
    pub schema_encoding: String,
    /// Message encoding (`json`, `protobuf`).
    pub message_encoding: String,
    /// The channel's sequence number of this message.
    pub sequence: u32,
    /// Log time, Unix ns.
    pub log_time: u64,
    /// The encoded message.
    pub data: Vec<u8>,
}

/// Everything of a file this crate writes.
#[derive(Debug, Clone, Default)]
pub struct Contents {
    /// Messages in log-time order.
    pub messages: Vec<Message>,
    /// Attachments: name, media type, bytes.
    pub attachments: Vec<(String, String, Vec<u8>)>,
    /// Metadata records: name, key-values.
    pub metadata: Vec<(String, BTreeMap<String, String>)>,
    /// Schemas by name: encoding and bytes (a protobuf `FileDescriptorSet`, a JSON schema).
    pub schemas: BTreeMap<String, (String, Vec<u8>)>,
}

impl Contents {
    /// The messages on `topic`.
    pub fn on<'a>(&'a self, topic: &'a str) -> impl Iterator<Item = &'a Message> + 'a {
        self.messages.iter().filter(move |m| m.topic == topic)
    }

    /// The JSON messages on `topic`, decoded; an error names the first that does not decode.
    pub fn json(&self, topic: &str) -> Result<Vec<serde_json::Value>, String> {
        self.on(topic)
            .map(|m| {
                serde_json::from_slice(&m.data).map_err(|e| format!("{topic}: message {} is not JSON: {e}", m.sequence))
            })
            .collect()
    }
}

/// Reads `path` whole.
pub fn read_file(path: &Path) -> Result<Contents, String> {
    let bytes = std::fs::read(path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    read_bytes(&bytes).map_err(|e| format!("{}: {e}", path.display()))
}

/// Reads an MCAP file's bytes.
pub fn read_bytes(bytes: &[u8]) -> Result<Contents, String> {
    let mut contents = Contents::default();
    for m in mcap::MessageStream::new(bytes).map_err(|e| format!("not an MCAP file: {e}"))? {
        let m = m.map_err(|e| format!("a message does not read: {e}"))?;
        let (schema_name, schema_encoding) = match &m.channel.schema {
            Some(s) => {
                contents.schemas.entry(s.name.clone()).or_insert_with(|| (s.encoding.clone(), s.data.to_vec()));
                (s.name.clone(), s.encoding.clone())
            }
            None => (String::new(), String::new()),
        };
        contents.messages.push(Message {
            topic: m.channel.topic.clone(),
            schema_name,
            schema_encoding,
            message_encoding: m.channel.message_encoding.clone(),
            sequence: m.sequence,
            log_time: m.log_time,
            data: m.data.into_owned(),
        });
    }
    contents.messages.sort_by_key(|m| m.log_time);
    for record in mcap::read::LinearReader::new(bytes).map_err(|e| format!("not an MCAP file: {e}"))? {
        match record.map_err(|e| format!("a record does not read: {e}"))? {
            mcap::records::Record::Attachment { header, data, .. } => {
                contents.attachments.push((header.name, header.media_type, data.into_owned()))
            }
            mcap::records::Record::Metadata(m) => contents.metadata.push((m.name, m.metadata)),
            _ => {}
        }
    }
    Ok(contents)
}
