//! `SceneError`: every message names the file, and the line where it is known.

use std::path::PathBuf;

#[derive(thiserror::Error, Debug)]
pub enum SceneError {
    /// A file could not be read (missing, unreadable, bad gzip stream).
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// A syntax or value error at a known line, e.g. `scene.obj:17: face index 9 out of range (8 vertices)`.
    #[error("{file}:{line}: {msg}")]
    Parse {
        file: String,
        line: usize,
        msg: String,
    },
    /// An error in a file where no line is known.
    #[error("{file}: {msg}")]
    File { file: String, msg: String },
    /// An error inside a file that another file (a TOML scene) referred to.
    #[error("{file}: {source}")]
    In {
        file: String,
        #[source]
        source: Box<SceneError>,
    },
    /// A spec that is neither a built-in nor an existing file or folder.
    #[error("unknown scene '{spec}': not a built-in ({builtins}) and no such file or folder")]
    UnknownScene { spec: String, builtins: String },
    /// A glTF file that cannot be read as a scene: what is wrong, by [`GltfProblem`].
    #[error("{file}: {what}")]
    Gltf { file: String, what: GltfProblem },
    /// A scene that fails `Scene::validate`.
    #[error("invalid scene '{scene}': {msg}")]
    Invalid { scene: String, msg: String },
}

/// What is wrong with a glTF file; each names the buffer, image, accessor or mesh.
#[derive(thiserror::Error, Debug, Clone, PartialEq)]
pub enum GltfProblem {
    /// The JSON or GLB container does not parse or validate, or a required part is missing.
    #[error("{0}")]
    Parse(String),
    /// A buffer's file or data URI cannot be read, or holds fewer bytes than it claims.
    #[error("buffer {index} ({uri}) cannot be read: {reason}")]
    MissingBuffer {
        index: usize,
        uri: String,
        reason: String,
    },
    /// An image's file or data cannot be read.
    #[error("image {index} ({uri}) cannot be read: {reason}")]
    MissingImage {
        index: usize,
        uri: String,
        reason: String,
    },
    /// An image's bytes are not a PNG or JPEG image.
    #[error("image {index} ({uri}) is not an image: {reason}")]
    NotAnImage {
        index: usize,
        uri: String,
        reason: String,
    },
    /// An accessor that reads outside its buffer view, has the wrong type, or holds an
    /// index past the vertices.
    #[error("accessor {index} ({what}) {reason}")]
    Accessor {
        index: usize,
        what: String,
        reason: String,
    },
    /// A `KHR_lights_punctual` light with a value out of range (a negative intensity, cone
    /// angles out of order or range, a node whose transform gives no direction).
    #[error("light {light}: {reason}")]
    Light { light: String, reason: String },
    /// A primitive that is not a triangle list.
    #[error("{mesh} primitive {primitive} has mode {mode}: only triangle lists (mode Triangles) are supported")]
    NotTriangles {
        mesh: String,
        primitive: usize,
        mode: String,
    },
}

impl SceneError {
    pub(crate) fn parse(file: &str, line: usize, msg: impl Into<String>) -> Self {
        SceneError::Parse {
            file: file.to_string(),
            line,
            msg: msg.into(),
        }
    }
    pub(crate) fn file(file: impl Into<String>, msg: impl Into<String>) -> Self {
        SceneError::File {
            file: file.into(),
            msg: msg.into(),
        }
    }
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        SceneError::Io {
            path: path.into(),
            source,
        }
    }
    pub(crate) fn within(self, file: impl Into<String>) -> Self {
        SceneError::In {
            file: file.into(),
            source: Box::new(self),
        }
    }
}
