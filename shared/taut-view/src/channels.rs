//! The view's channels as data: topic, schema (name, encoding, bytes) and message
//! encoding of each, and the bytes of each message. The live server advertises these,
//! and a log that holds the scene writes the same: the scene and the transform with
//! Foxglove's well-known schema names (`foxglove.SceneUpdate`, `foxglove.FrameTransform`,
//! protobuf, the schema a serialized `google.protobuf.FileDescriptorSet` with every
//! file it needs), the status channels as JSON with a JSON Schema.

use crate::status;
use foxglove::schemas::{FrameTransform, PointCloud, SceneUpdate};
use foxglove::Encode;
use serde::Serialize;

/// One of the view's channels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Stream {
    /// `scene`: the 3D scene (`foxglove.SceneUpdate`).
    Scene,
    /// `transform`: world → platform (`foxglove.FrameTransform`).
    Transform,
    /// `view/error`: tracking error per axis (JSON).
    Error,
    /// `view/tensions`: tensions and setpoints (JSON).
    Tensions,
    /// `view/latency`: each hop's latency (JSON).
    Latency,
    /// `view/nodes`: each node's state (JSON).
    Nodes,
    /// `workspace`: the feasible points coloured by margin (`foxglove.PointCloud`),
    /// computed once ([`crate::scene::WorkspaceCloud`]).
    Workspace,
}

/// What a channel is, as a server advertises it and a log records it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ChannelSpec {
    /// Topic name.
    pub topic: &'static str,
    /// Schema name (a well-known one for the scene and the transform).
    pub schema_name: &'static str,
    /// Schema encoding: `protobuf` or `jsonschema`.
    pub schema_encoding: &'static str,
    /// Message encoding: `protobuf` or `json`.
    pub message_encoding: &'static str,
}

impl Stream {
    /// Every channel, in the order they are advertised.
    pub const ALL: [Stream; 7] = [
        Stream::Scene,
        Stream::Transform,
        Stream::Error,
        Stream::Tensions,
        Stream::Latency,
        Stream::Nodes,
        Stream::Workspace,
    ];

    /// Its description.
    pub fn spec(self) -> ChannelSpec {
        let proto = |topic, schema_name| ChannelSpec {
            topic,
            schema_name,
            schema_encoding: "protobuf",
            message_encoding: "protobuf",
        };
        let json = |topic, schema_name| ChannelSpec {
            topic,
            schema_name,
            schema_encoding: "jsonschema",
            message_encoding: "json",
        };
        match self {
            Stream::Scene => proto("scene", "foxglove.SceneUpdate"),
            Stream::Transform => proto("transform", "foxglove.FrameTransform"),
            Stream::Error => json("view/error", "taut.view.Error"),
            Stream::Tensions => json("view/tensions", "taut.view.Tensions"),
            Stream::Latency => json("view/latency", "taut.view.Latency"),
            Stream::Nodes => json("view/nodes", "taut.view.Nodes"),
            Stream::Workspace => proto("workspace", "foxglove.PointCloud"),
        }
    }

    /// Its schema's bytes: the `FileDescriptorSet` of a protobuf channel, the JSON
    /// Schema of a JSON one.
    pub fn schema_data(self) -> Vec<u8> {
        let proto = |s: Option<foxglove::Schema>| s.map_or(Vec::new(), |s| s.data.into_owned());
        let json = |v: serde_json::Value| v.to_string().into_bytes();
        match self {
            Stream::Scene => proto(SceneUpdate::get_schema()),
            Stream::Transform => proto(FrameTransform::get_schema()),
            Stream::Error => json(status::error_schema()),
            Stream::Tensions => json(status::tensions_schema()),
            Stream::Latency => json(status::latency_schema()),
            Stream::Nodes => json(status::nodes_schema()),
            Stream::Workspace => proto(PointCloud::get_schema()),
        }
    }

    /// Its schema for the Foxglove SDK.
    pub fn schema(self) -> foxglove::Schema {
        let s = self.spec();
        foxglove::Schema::new(s.schema_name, s.schema_encoding, self.schema_data())
    }
}

/// Why a message could not be encoded (never for a well-formed message into memory).
#[derive(Debug, thiserror::Error)]
#[error("encoding a view message: {0}")]
pub struct EncodeError(String);

/// Appends the protobuf bytes of a well-known message (a scene, a transform) to `out`.
pub fn encode_proto<T: Encode>(msg: &T, out: &mut Vec<u8>) -> Result<(), EncodeError> {
    msg.encode(out).map_err(|e| EncodeError(e.to_string()))
}

/// Appends the JSON bytes of a status payload to `out`.
pub fn encode_json<T: Serialize>(msg: &T, out: &mut Vec<u8>) -> Result<(), EncodeError> {
    serde_json::to_writer(out, msg).map_err(|e| EncodeError(e.to_string()))
}
