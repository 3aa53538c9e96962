//! Operators who are not root: the control socket of a configured group.
//!
//! iceoryx2 0.10 makes every shared-memory file and socket of its own owner-only (mode
//! 0600; with its `dev_permissions` feature, everyone's), so a process of another user can
//! neither create a node beside root's nor open root's services. Access for a group is
//! therefore a Unix stream socket the supervisor serves beside its iceoryx2 services:
//! `<runtime dir>/<instance>/control.sock` (runtime dir `/run/tactus`, or
//! `$TACTUS_RUNTIME_DIR`), the directory `root:<group>` mode 0750 and the socket mode 0660,
//! others nothing. It carries the same fixed-size [`Request`] and [`Response`] as the
//! request service, one answer per request, validated by the same code; telemetry is a
//! status request at the telemetry rate. The real-time services stay owner-only.

use std::io::{Read, Write};
use std::os::unix::fs::PermissionsExt;
use std::os::unix::net::{UnixListener, UnixStream};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};
use tactus_core::wire::messages::{Request, Response};

pub use tactus_core::wire::messages::places::DEFAULT_RUNTIME_DIR;
use tactus_core::wire::messages::places::{CONTROL_SOCKET_FILE, RUNTIME_DIR_ENV};

/// The runtime directory in force.
pub fn runtime_dir() -> PathBuf {
    std::env::var_os(RUNTIME_DIR_ENV).map_or_else(|| PathBuf::from(DEFAULT_RUNTIME_DIR), PathBuf::from)
}

/// The control socket of `instance` (a validated instance name).
pub fn control_socket(instance: &str) -> PathBuf {
    runtime_dir().join(instance).join(CONTROL_SOCKET_FILE)
}

/// The group id of group `name`.
pub fn group_id(name: &str) -> Result<u32, String> {
    let c = std::ffi::CString::new(name).map_err(|_| format!("group `{name}`: not a group name"))?;
    let mut buf = vec![0 as libc::c_char; 16 * 1024];
    // SAFETY: `grp` and `buf` outlive the call; getgrnam_r writes only into them.
    let mut grp: libc::group = unsafe { std::mem::zeroed() };
    let mut found: *mut libc::group = std::ptr::null_mut();
    let rc = unsafe { libc::getgrnam_r(c.as_ptr(), &mut grp, buf.as_mut_ptr(), buf.len(), &mut found) };
    if rc != 0 || found.is_null() {
        return Err(format!("group `{name}` does not exist on this host (create it: groupadd {name})"));
    }
    Ok(grp.gr_gid)
}

/// The name of group `gid`, if it has one.
pub fn group_name(gid: u32) -> Option<String> {
    let mut buf = vec![0 as libc::c_char; 16 * 1024];
    // SAFETY: as in `group_id`.
    let mut grp: libc::group = unsafe { std::mem::zeroed() };
    let mut found: *mut libc::group = std::ptr::null_mut();
    let rc = unsafe { libc::getgrgid_r(gid, &mut grp, buf.as_mut_ptr(), buf.len(), &mut found) };
    if rc != 0 || found.is_null() {
        return None;
    }
    // SAFETY: getgrgid_r set gr_name to a NUL-terminated string inside `buf`.
    Some(unsafe { std::ffi::CStr::from_ptr(grp.gr_name) }.to_string_lossy().into_owned())
}

fn chown(path: &Path, gid: u32) -> std::io::Result<()> {
    std::os::unix::fs::chown(path, None, Some(gid))
}

/// Messages that are plain numbers (any bit pattern is a value), sent as their bytes.
trait Plain: Copy {}
impl Plain for Request {}
impl Plain for Response {}

fn bytes_of<T: Plain>(v: &T) -> &[u8] {
    // SAFETY: `T` is `#[repr(C)]` plain data; reading its bytes is always defined.
    unsafe { std::slice::from_raw_parts((v as *const T).cast::<u8>(), std::mem::size_of::<T>()) }
}

fn from_bytes<T: Plain>(b: &[u8]) -> T {
    assert_eq!(b.len(), std::mem::size_of::<T>());
    // SAFETY: the length matches and every bit pattern of `T` is a value (plain numbers).
    unsafe { std::ptr::read_unaligned(b.as_ptr().cast::<T>()) }
}

/// One connection: the request bytes read so far.
struct Connection {
    stream: UnixStream,
    buf: Vec<u8>,
}

/// The supervisor's end: a listening socket and its connections, served without blocking.
#[derive(Debug)]
pub struct ControlSocket {
    listener: UnixListener,
    path: PathBuf,
    connections: Vec<Connection>,
    group: String,
}

impl std::fmt::Debug for Connection {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Connection").field("read", &self.buf.len()).finish_non_exhaustive()
    }
}

/// Connections served at once.
pub const MAX_SOCKET_CLIENTS: usize = crate::MAX_CLIENTS;

impl ControlSocket {
    /// Makes `instance`'s directory (`root:group`, 0750) and socket (0660) for group
    /// `group`; a stale socket of a dead daemon is replaced.
    pub fn bind(instance: &str, group: &str) -> Result<Self, String> {
        let gid = group_id(group)?;
        let path = control_socket(instance);
        let dir = path.parent().expect("a socket in a directory").to_owned();
        let fail = |what: &str, e: std::io::Error| format!("control socket {}: {what}: {e}", path.display());
        std::fs::create_dir_all(&dir).map_err(|e| fail("create its directory", e))?;
        chown(&dir, gid).map_err(|e| fail("give its directory to the group", e))?;
        std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o750))
            .map_err(|e| fail("set its directory's mode", e))?;
        match std::fs::remove_file(&path) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => return Err(fail("remove the stale one", e)),
            _ => {}
        }
        let listener = UnixListener::bind(&path).map_err(|e| fail("bind", e))?;
        chown(&path, gid).map_err(|e| fail("give it to the group", e))?;
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o660)).map_err(|e| fail("set its mode", e))?;
        listener.set_nonblocking(true).map_err(|e| fail("make it non-blocking", e))?;
        Ok(ControlSocket { listener, path, connections: Vec::new(), group: group.to_owned() })
    }

    /// The socket's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The group it serves.
    pub fn group(&self) -> &str {
        &self.group
    }

    /// Accepts what connects, reads what came, and answers every whole request with
    /// `answer`; returns the requests answered. Waits only on a client that does not read
    /// its answers, at most 100 ms per answer (then it is dropped); nothing else blocks.
    pub fn serve(&mut self, mut answer: impl FnMut(&Request) -> Response) -> usize {
        while let Ok((stream, _)) = self.listener.accept() {
            if self.connections.len() >= MAX_SOCKET_CLIENTS || stream.set_nonblocking(true).is_err() {
                continue; // dropped: the client sees the connection closed
            }
            self.connections.push(Connection { stream, buf: Vec::with_capacity(std::mem::size_of::<Request>()) });
        }
        let mut answered = 0;
        let size = std::mem::size_of::<Request>();
        self.connections.retain_mut(|c| {
            let mut chunk = [0u8; 4096];
            loop {
                let want = size - c.buf.len();
                let take = want.min(chunk.len());
                match c.stream.read(&mut chunk[..take]) {
                    Ok(0) => return false,
                    Ok(n) => {
                        c.buf.extend_from_slice(&chunk[..n]);
                        if c.buf.len() == size {
                            let request: Request = from_bytes(&c.buf);
                            c.buf.clear();
                            let response = answer(&request);
                            answered += 1;
                            // A whole answer or none: briefly blocking for a slow reader.
                            let sent = c.stream.set_nonblocking(false).is_ok()
                                && c.stream.set_write_timeout(Some(Duration::from_millis(100))).is_ok()
                                && c.stream.write_all(bytes_of(&response)).is_ok()
                                && c.stream.set_nonblocking(true).is_ok();
                            if !sent {
                                return false;
                            }
                        }
                    }
                    Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => return true,
                    Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                    Err(_) => return false,
                }
            }
        });
        answered
    }
}

impl Drop for ControlSocket {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
    }
}

/// Why the control socket gave no answer.
#[derive(Debug, thiserror::Error)]
pub enum SocketError {
    /// The socket is there but this user may not use it.
    #[error("instance `{instance}` is served to group `{group}` only ({path}): this user is not in it (ask for `usermod -aG {group} $USER`, then log in again)")]
    NotInGroup {
        /// Instance.
        instance: String,
        /// The group owning the socket's directory.
        group: String,
        /// The socket.
        path: String,
    },
    /// Connecting, sending or receiving failed.
    #[error("control socket {path}: {detail}")]
    Io {
        /// The socket.
        path: String,
        /// What failed.
        detail: String,
    },
    /// No answer in time.
    #[error("control socket {path}: no answer within {timeout:?}")]
    Timeout {
        /// The socket.
        path: String,
        /// How long it waited.
        timeout: Duration,
    },
}

/// A client's end of the control socket.
#[derive(Debug)]
pub struct SocketClient {
    stream: UnixStream,
    path: PathBuf,
}

impl SocketClient {
    /// Connects to `instance`'s control socket; `None` when the instance has none (no
    /// group is configured, or no daemon runs there).
    pub fn connect(instance: &str) -> Result<Option<SocketClient>, SocketError> {
        let path = control_socket(instance);
        let dir = path.parent().expect("a socket in a directory");
        let Ok(meta) = std::fs::metadata(dir) else { return Ok(None) };
        match UnixStream::connect(&path) {
            Ok(stream) => Ok(Some(SocketClient { stream, path })),
            Err(e) if e.kind() == std::io::ErrorKind::PermissionDenied => {
                use std::os::unix::fs::MetadataExt;
                let group = group_name(meta.gid()).unwrap_or_else(|| format!("gid {}", meta.gid()));
                Err(SocketError::NotInGroup { instance: instance.to_owned(), group, path: path.display().to_string() })
            }
            // No socket (a dead daemon's directory, or none yet).
            Err(_) => Ok(None),
        }
    }

    /// Sends `request` and waits up to `timeout` for its answer.
    pub fn request(&mut self, request: &Request, timeout: Duration) -> Result<Response, SocketError> {
        let path = self.path.display().to_string();
        let io = |e: std::io::Error| SocketError::Io { path: path.clone(), detail: e.to_string() };
        self.stream.set_write_timeout(Some(timeout)).map_err(io)?;
        self.stream.write_all(bytes_of(request)).map_err(io)?;
        let mut buf = vec![0u8; std::mem::size_of::<Response>()];
        let deadline = Instant::now() + timeout;
        let mut filled = 0;
        while filled < buf.len() {
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Err(SocketError::Timeout { path, timeout });
            }
            self.stream.set_read_timeout(Some(left)).map_err(io)?;
            match self.stream.read(&mut buf[filled..]) {
                Ok(0) => {
                    return Err(SocketError::Io { path, detail: "the daemon closed the connection".into() });
                }
                Ok(n) => filled += n,
                Err(e) if matches!(e.kind(), std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut) => {
                    return Err(SocketError::Timeout { path, timeout });
                }
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => return Err(io(e)),
            }
        }
        Ok(from_bytes(&buf))
    }
}
