//! The JSON schemas of the Foxglove message types the recording writes (the `foxglove.*`
//! names are what Foxglove's panels look for; the fields are those of Foxglove's schemas,
//! <https://docs.foxglove.dev/docs/visualization/message-schemas>, as far as they are used).

/// `foxglove.Log`, the Log panel's messages.
pub const LOG: &str = r##"{
  "title": "foxglove.Log",
  "type": "object",
  "properties": {
    "timestamp": {"$ref": "#/$defs/time"},
    "level": {"type": "integer", "description": "1 debug, 2 info, 3 warning, 4 error, 5 fatal"},
    "message": {"type": "string"},
    "name": {"type": "string"},
    "file": {"type": "string"},
    "line": {"type": "integer"}
  },
  "$defs": {"time": {"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}}}
}"##;

/// `foxglove.FrameTransforms`: the frame tree of the 3D panel.
pub const FRAME_TRANSFORMS: &str = r##"{
  "title": "foxglove.FrameTransforms",
  "type": "object",
  "properties": {
    "transforms": {"type": "array", "items": {
      "title": "foxglove.FrameTransform",
      "type": "object",
      "properties": {
        "timestamp": {"$ref": "#/$defs/time"},
        "parent_frame_id": {"type": "string"},
        "child_frame_id": {"type": "string"},
        "translation": {"$ref": "#/$defs/vector3"},
        "rotation": {"$ref": "#/$defs/quaternion"}
      }
    }}
  },
  "$defs": {
    "time": {"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}},
    "vector3": {"type": "object", "properties": {"x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"}}},
    "quaternion": {"type": "object", "properties": {"x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"}, "w": {"type": "number"}}}
  }
}"##;

/// `foxglove.SceneUpdate`: entities of primitives (cubes, spheres, cylinders, lines) in frames.
pub const SCENE_UPDATE: &str = r##"{
  "title": "foxglove.SceneUpdate",
  "type": "object",
  "properties": {
    "deletions": {"type": "array", "items": {"type": "object"}},
    "entities": {"type": "array", "items": {
      "title": "foxglove.SceneEntity",
      "type": "object",
      "properties": {
        "timestamp": {"$ref": "#/$defs/time"},
        "frame_id": {"type": "string"},
        "id": {"type": "string"},
        "lifetime": {"$ref": "#/$defs/time", "description": "0: until replaced"},
        "frame_locked": {"type": "boolean"},
        "metadata": {"type": "array", "items": {"type": "object"}},
        "arrows": {"type": "array", "items": {"type": "object"}},
        "cubes": {"type": "array", "items": {"$ref": "#/$defs/solid"}},
        "spheres": {"type": "array", "items": {"$ref": "#/$defs/solid"}},
        "cylinders": {"type": "array", "items": {"$ref": "#/$defs/solid"}},
        "lines": {"type": "array", "items": {"type": "object", "properties": {
          "type": {"type": "integer", "description": "0 strip, 1 loop, 2 list"},
          "pose": {"$ref": "#/$defs/pose"},
          "thickness": {"type": "number"},
          "scale_invariant": {"type": "boolean"},
          "points": {"type": "array", "items": {"$ref": "#/$defs/vector3"}},
          "color": {"$ref": "#/$defs/color"},
          "colors": {"type": "array", "items": {"$ref": "#/$defs/color"}},
          "indices": {"type": "array", "items": {"type": "integer"}}
        }}},
        "triangles": {"type": "array", "items": {"type": "object"}},
        "texts": {"type": "array", "items": {"type": "object"}},
        "models": {"type": "array", "items": {"type": "object"}}
      }
    }}
  },
  "$defs": {
    "time": {"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}},
    "vector3": {"type": "object", "properties": {"x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"}}},
    "quaternion": {"type": "object", "properties": {"x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"}, "w": {"type": "number"}}},
    "pose": {"type": "object", "properties": {"position": {"$ref": "#/$defs/vector3"}, "orientation": {"$ref": "#/$defs/quaternion"}}},
    "color": {"type": "object", "properties": {"r": {"type": "number"}, "g": {"type": "number"}, "b": {"type": "number"}, "a": {"type": "number"}}},
    "solid": {"type": "object", "properties": {
      "pose": {"$ref": "#/$defs/pose"},
      "size": {"$ref": "#/$defs/vector3", "description": "m: a cylinder's x, y diameters and z height"},
      "bottom_scale": {"type": "number"},
      "top_scale": {"type": "number"},
      "color": {"$ref": "#/$defs/color"}
    }}
  }
}"##;

/// `foxglove.RawAudio`: PCM audio in chunks, for the Audio panel.
pub const RAW_AUDIO: &str = r##"{
  "title": "foxglove.RawAudio",
  "type": "object",
  "properties": {
    "timestamp": {"$ref": "#/$defs/time"},
    "data": {"type": "string", "contentEncoding": "base64"},
    "format": {"type": "string", "description": "pcm-s16: signed 16-bit little-endian"},
    "sample_rate": {"type": "integer"},
    "number_of_channels": {"type": "integer"}
  },
  "$defs": {"time": {"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}}}
}"##;
