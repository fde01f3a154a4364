//! The ROS 2 message definitions the log uses (`ros2msg` schemas), as rosbag2
//! writes them: the type's own `.msg` text, then every type it uses once, each
//! after a line of 80 `=` and `MSG: package/Type`. The standard types are the
//! ROS 2 Jazzy definitions (checked against rosbags' type store by the Python
//! test); `skein_msgs/*` are Skein's own.

/// A message type: its name as rosbag2 records it, its definition, what it uses.
#[derive(Debug, Clone, Copy)]
pub struct MsgType {
    /// `package/msg/Name`.
    pub name: &'static str,
    pub definition: &'static str,
    pub uses: &'static [&'static MsgType],
}

impl MsgType {
    /// `package/Name`, as the definitions refer to it.
    pub fn short_name(&self) -> String {
        self.name.replacen("/msg/", "/", 1)
    }

    /// The `ros2msg` schema text: this type's definition and each type it uses,
    /// depth first, once.
    pub fn schema_text(&self) -> String {
        let mut seen: Vec<&'static str> = Vec::new();
        let mut order: Vec<&MsgType> = Vec::new();
        fn visit<'a>(t: &'a MsgType, seen: &mut Vec<&'static str>, order: &mut Vec<&'a MsgType>) {
            for u in t.uses {
                if !seen.contains(&u.name) {
                    seen.push(u.name);
                    order.push(u);
                    visit(u, seen, order);
                }
            }
        }
        visit(self, &mut seen, &mut order);
        let mut text = self.definition.to_string();
        for t in order {
            text.push('\n');
            text.push_str(&"=".repeat(80));
            text.push_str(&format!("\nMSG: {}\n", t.short_name()));
            text.push_str(t.definition);
        }
        text
    }
}

pub const TIME: MsgType = MsgType {
    name: "builtin_interfaces/msg/Time",
    definition: "int32 sec\nuint32 nanosec\n",
    uses: &[],
};
pub const DURATION: MsgType = MsgType {
    name: "builtin_interfaces/msg/Duration",
    definition: "int32 sec\nuint32 nanosec\n",
    uses: &[],
};
pub const HEADER: MsgType = MsgType {
    name: "std_msgs/msg/Header",
    definition: "builtin_interfaces/Time stamp\nstring frame_id\n",
    uses: &[&TIME],
};
pub const POINT: MsgType = MsgType {
    name: "geometry_msgs/msg/Point",
    definition: "float64 x\nfloat64 y\nfloat64 z\n",
    uses: &[],
};
pub const VECTOR3: MsgType = MsgType {
    name: "geometry_msgs/msg/Vector3",
    definition: "float64 x\nfloat64 y\nfloat64 z\n",
    uses: &[],
};
pub const QUATERNION: MsgType = MsgType {
    name: "geometry_msgs/msg/Quaternion",
    definition: "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n",
    uses: &[],
};
pub const POSE: MsgType = MsgType {
    name: "geometry_msgs/msg/Pose",
    definition: "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation\n",
    uses: &[&POINT, &QUATERNION],
};
pub const POSE_STAMPED: MsgType = MsgType {
    name: "geometry_msgs/msg/PoseStamped",
    definition: "std_msgs/Header header\ngeometry_msgs/Pose pose\n",
    uses: &[&HEADER, &POSE],
};
pub const TWIST: MsgType = MsgType {
    name: "geometry_msgs/msg/Twist",
    definition: "geometry_msgs/Vector3 linear\ngeometry_msgs/Vector3 angular\n",
    uses: &[&VECTOR3],
};
pub const POSE_WITH_COVARIANCE: MsgType = MsgType {
    name: "geometry_msgs/msg/PoseWithCovariance",
    definition: "geometry_msgs/Pose pose\nfloat64[36] covariance\n",
    uses: &[&POSE],
};
pub const TWIST_WITH_COVARIANCE: MsgType = MsgType {
    name: "geometry_msgs/msg/TwistWithCovariance",
    definition: "geometry_msgs/Twist twist\nfloat64[36] covariance\n",
    uses: &[&TWIST],
};
pub const ODOMETRY: MsgType = MsgType {
    name: "nav_msgs/msg/Odometry",
    definition: "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/PoseWithCovariance pose\ngeometry_msgs/TwistWithCovariance twist\n",
    uses: &[&HEADER, &POSE_WITH_COVARIANCE, &TWIST_WITH_COVARIANCE],
};
pub const ACCEL: MsgType = MsgType {
    name: "geometry_msgs/msg/Accel",
    definition: "geometry_msgs/Vector3 linear\ngeometry_msgs/Vector3 angular\n",
    uses: &[&VECTOR3],
};
pub const ACCEL_STAMPED: MsgType = MsgType {
    name: "geometry_msgs/msg/AccelStamped",
    definition: "std_msgs/Header header\ngeometry_msgs/Accel accel\n",
    uses: &[&HEADER, &ACCEL],
};
pub const VECTOR3_STAMPED: MsgType = MsgType {
    name: "geometry_msgs/msg/Vector3Stamped",
    definition: "std_msgs/Header header\ngeometry_msgs/Vector3 vector\n",
    uses: &[&HEADER, &VECTOR3],
};
pub const MULTI_ARRAY_DIMENSION: MsgType = MsgType {
    name: "std_msgs/msg/MultiArrayDimension",
    definition: "string label\nuint32 size\nuint32 stride\n",
    uses: &[],
};
pub const MULTI_ARRAY_LAYOUT: MsgType = MsgType {
    name: "std_msgs/msg/MultiArrayLayout",
    definition: "std_msgs/MultiArrayDimension[] dim\nuint32 data_offset\n",
    uses: &[&MULTI_ARRAY_DIMENSION],
};
pub const FLOAT64_MULTI_ARRAY: MsgType = MsgType {
    name: "std_msgs/msg/Float64MultiArray",
    definition: "std_msgs/MultiArrayLayout layout\nfloat64[] data\n",
    uses: &[&MULTI_ARRAY_LAYOUT],
};
pub const TRANSFORM: MsgType = MsgType {
    name: "geometry_msgs/msg/Transform",
    definition: "geometry_msgs/Vector3 translation\ngeometry_msgs/Quaternion rotation\n",
    uses: &[&VECTOR3, &QUATERNION],
};
pub const TRANSFORM_STAMPED: MsgType = MsgType {
    name: "geometry_msgs/msg/TransformStamped",
    definition:
        "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/Transform transform\n",
    uses: &[&HEADER, &TRANSFORM],
};
pub const TF_MESSAGE: MsgType = MsgType {
    name: "tf2_msgs/msg/TFMessage",
    definition: "geometry_msgs/TransformStamped[] transforms\n",
    uses: &[&TRANSFORM_STAMPED],
};
pub const STRING: MsgType = MsgType {
    name: "std_msgs/msg/String",
    definition: "string data\n",
    uses: &[],
};
pub const COLOR_RGBA: MsgType = MsgType {
    name: "std_msgs/msg/ColorRGBA",
    definition: "float32 r\nfloat32 g\nfloat32 b\nfloat32 a\n",
    uses: &[],
};
pub const COMPRESSED_IMAGE: MsgType = MsgType {
    name: "sensor_msgs/msg/CompressedImage",
    definition: "std_msgs/Header header\nstring format\nuint8[] data\n",
    uses: &[&HEADER],
};
pub const UV_COORDINATE: MsgType = MsgType {
    name: "visualization_msgs/msg/UVCoordinate",
    definition: "float32 u\nfloat32 v\n",
    uses: &[],
};
pub const MESH_FILE: MsgType = MsgType {
    name: "visualization_msgs/msg/MeshFile",
    definition: "string filename\nuint8[] data\n",
    uses: &[],
};
pub const MARKER: MsgType = MsgType {
    name: "visualization_msgs/msg/Marker",
    definition: "int32 ARROW=0\nint32 CUBE=1\nint32 SPHERE=2\nint32 CYLINDER=3\nint32 LINE_STRIP=4\n\
int32 LINE_LIST=5\nint32 CUBE_LIST=6\nint32 SPHERE_LIST=7\nint32 POINTS=8\nint32 TEXT_VIEW_FACING=9\n\
int32 MESH_RESOURCE=10\nint32 TRIANGLE_LIST=11\nint32 ARROW_STRIP=12\nint32 ADD=0\nint32 MODIFY=0\n\
int32 DELETE=2\nint32 DELETEALL=3\n\
std_msgs/Header header\nstring ns\nint32 id\nint32 type\nint32 action\ngeometry_msgs/Pose pose\n\
geometry_msgs/Vector3 scale\nstd_msgs/ColorRGBA color\nbuiltin_interfaces/Duration lifetime\n\
bool frame_locked\ngeometry_msgs/Point[] points\nstd_msgs/ColorRGBA[] colors\nstring texture_resource\n\
sensor_msgs/CompressedImage texture\nvisualization_msgs/UVCoordinate[] uv_coordinates\nstring text\n\
string mesh_resource\nvisualization_msgs/MeshFile mesh_file\nbool mesh_use_embedded_materials\n",
    uses: &[
        &HEADER,
        &POSE,
        &VECTOR3,
        &COLOR_RGBA,
        &DURATION,
        &COMPRESSED_IMAGE,
        &UV_COORDINATE,
        &MESH_FILE,
    ],
};
pub const MARKER_ARRAY: MsgType = MsgType {
    name: "visualization_msgs/msg/MarkerArray",
    definition: "visualization_msgs/Marker[] markers\n",
    uses: &[&MARKER],
};
/// One transmission of the formation's network (events.csv's row).
pub const TRANSMISSION: MsgType = MsgType {
    name: "skein_msgs/msg/Transmission",
    definition: "# One message of the formation's network, as events.csv records it.\n\
std_msgs/Header header\n\
# The UAV that sent it.\nuint32 sender\n\
# trigger (held control updated) or monitor (data for the event rule).\nstring kind\n\
# UAVs whose link delivers it (after its latency).\nuint32[] receivers\n\
# UAVs whose link lost it.\nuint32[] lost\n",
    uses: &[&HEADER],
};
/// One denial-of-service window of the scenario's attack.
pub const ATTACK_WINDOW: MsgType = MsgType {
    name: "skein_msgs/msg/AttackWindow",
    definition: "# A denial-of-service window: the network delivers nothing in [start, end).\n\
std_msgs/Header header\nbuiltin_interfaces/Time start\nbuiltin_interfaces/Time end\n\
# The scenario's attack model (windows, periodic, random).\nstring model\n",
    uses: &[&HEADER, &TIME],
};

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_schema_lists_every_type_it_uses_once_after_its_own() {
        let text = ODOMETRY.schema_text();
        assert!(text.starts_with("std_msgs/Header header\n"));
        for used in [
            "std_msgs/Header",
            "builtin_interfaces/Time",
            "geometry_msgs/PoseWithCovariance",
            "geometry_msgs/Pose",
            "geometry_msgs/Point",
            "geometry_msgs/Quaternion",
            "geometry_msgs/TwistWithCovariance",
            "geometry_msgs/Twist",
            "geometry_msgs/Vector3",
        ] {
            assert_eq!(
                text.matches(&format!("\nMSG: {used}\n")).count(),
                1,
                "{used}"
            );
        }
        assert_eq!(text.matches(&"=".repeat(80)).count(), 9);
    }
}
