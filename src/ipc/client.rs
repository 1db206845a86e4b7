//! A blocking client of the control socket (what `lwrd ctl` and `lwrd demo` use).

use super::protocol::{RpcError, VERSION};
use serde_json::{Value, json};
use std::io::{BufRead, BufReader, Write};
use std::os::unix::net::UnixStream;
use std::path::Path;

/// What can go wrong talking to the daemon.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ClientError {
    /// The socket could not be reached or the connection broke.
    #[error("{path}: {source}")]
    Io {
        /// The socket path.
        path: String,
        /// The error.
        source: std::io::Error,
    },
    /// The daemon answered with an error.
    #[error("{0}")]
    Rpc(RpcError),
    /// The daemon's answer was not what the protocol says.
    #[error("unexpected answer from the daemon: {0}")]
    Protocol(String),
}

/// A connection to the daemon.
#[derive(Debug)]
pub struct Client {
    reader: BufReader<UnixStream>,
    writer: UnixStream,
    path: String,
    next_id: u64,
}

impl Client {
    /// Connects to the socket at `path`.
    ///
    /// # Errors
    /// [`ClientError::Io`] naming the path.
    pub fn connect(path: &Path) -> Result<Self, ClientError> {
        let io = |source| ClientError::Io { path: path.display().to_string(), source };
        let writer = UnixStream::connect(path).map_err(io)?;
        let reader = BufReader::new(writer.try_clone().map_err(io)?);
        Ok(Self { reader, writer, path: path.display().to_string(), next_id: 1 })
    }

    fn io(&self, source: std::io::Error) -> ClientError {
        ClientError::Io { path: self.path.clone(), source }
    }

    /// Sends a request; returns its id.
    ///
    /// # Errors
    /// [`ClientError::Io`] if the connection broke.
    pub fn send(&mut self, method: &str, params: Option<Value>) -> Result<u64, ClientError> {
        let id = self.next_id;
        self.next_id += 1;
        let mut request = json!({"v": VERSION, "id": id, "method": method});
        if let Some(p) = params {
            request["params"] = p;
        }
        let mut line = request.to_string();
        line.push('\n');
        self.writer.write_all(line.as_bytes()).map_err(|e| self.io(e))?;
        Ok(id)
    }

    /// Reads the next line from the daemon as JSON.
    ///
    /// # Errors
    /// [`ClientError::Io`] if the connection broke or closed; [`ClientError::Protocol`] if
    /// the line is not JSON.
    pub fn next_message(&mut self) -> Result<Value, ClientError> {
        let mut line = String::new();
        let n = self.reader.read_line(&mut line).map_err(|e| self.io(e))?;
        if n == 0 {
            let closed = std::io::Error::new(std::io::ErrorKind::UnexpectedEof, "closed");
            return Err(self.io(closed));
        }
        serde_json::from_str(&line).map_err(|e| ClientError::Protocol(format!("{e}: {line}")))
    }

    /// Sends a request and waits for its response (skipping stream messages meanwhile).
    ///
    /// # Errors
    /// [`ClientError::Rpc`] with the daemon's error; I/O and protocol errors.
    pub fn call(&mut self, method: &str, params: Option<Value>) -> Result<Value, ClientError> {
        let id = match self.send(method, params) {
            Ok(id) => id,
            // The daemon may have refused the connection (and closed it) before the request
            // went out: its reason is waiting to be read.
            Err(e) => match self.next_message() {
                Ok(m) if m["ok"] == json!(false) => return Err(rpc_error(&m)),
                _ => return Err(e),
            },
        };
        loop {
            let message = self.next_message()?;
            if message.get("event").is_some() {
                continue;
            }
            if message["id"] != json!(id) {
                // An error about something that had no id (line too long, refused).
                if message["id"].is_null() && message["ok"] == json!(false) {
                    return Err(rpc_error(&message));
                }
                continue;
            }
            return match message["ok"].as_bool() {
                Some(true) => Ok(message["result"].clone()),
                Some(false) => Err(rpc_error(&message)),
                None => Err(ClientError::Protocol(message.to_string())),
            };
        }
    }
}

fn rpc_error(message: &Value) -> ClientError {
    match serde_json::from_value::<RpcError>(message["error"].clone()) {
        Ok(e) => ClientError::Rpc(e),
        Err(_) => ClientError::Protocol(message.to_string()),
    }
}
