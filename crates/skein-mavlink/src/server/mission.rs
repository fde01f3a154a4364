//! The mission protocol of a simulated vehicle (MAVLink's mission microservice,
//! as PX4 answers it): upload (MISSION_COUNT, then the vehicle requests each item
//! with MISSION_REQUEST_INT), download (MISSION_REQUEST_LIST), clear, set current;
//! MISSION_ITEM and MISSION_REQUEST (float) are taken too. What is uploaded is
//! kept as sent, for download, and flown as Skein mission items, one per
//! MAVLink item so sequence numbers match.

use crate::frames::{yaw_enu_from_ned, GeoOrigin};
use mavlink::dialects::common::*;
use nalgebra::Vector3;
use skein_sim::MissionItem;

/// A vehicle resends its request for the next item after this many seconds
/// without it, and cancels the upload after this many resends.
pub const REQUEST_RETRY_S: f64 = 0.5;
pub const REQUEST_RETRIES: u32 = 6;

/// An upload in progress.
#[derive(Debug, Clone)]
struct Upload {
    count: u16,
    items: Vec<MISSION_ITEM_INT_DATA>,
    link: usize,
    partner: (u8, u8),
    last_request_s: f64,
    retries: u32,
}

/// What an upload step asks of the server.
#[derive(Debug, Clone, PartialEq)]
pub enum Step {
    /// Send this on the upload's link.
    Reply(MavMessage),
    /// Done: fly these (already converted) and acknowledge with this.
    Finished(Vec<MissionItem>, MavMessage),
    /// Done but refused: acknowledge with this (the error), and why.
    Refused(MavMessage, String),
}

/// A vehicle's mission as uploaded, and the upload under way.
#[derive(Debug, Clone, Default)]
pub struct MissionStore {
    pub items: Vec<MISSION_ITEM_INT_DATA>,
    upload: Option<Upload>,
}

pub fn ack(partner: (u8, u8), result: MavMissionResult, kind: MavMissionType) -> MavMessage {
    MavMessage::MISSION_ACK(MISSION_ACK_DATA {
        target_system: partner.0,
        target_component: partner.1,
        mavtype: result,
        mission_type: kind,
        ..Default::default()
    })
}

fn request(partner: (u8, u8), seq: u16) -> MavMessage {
    MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
        seq,
        target_system: partner.0,
        target_component: partner.1,
        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
    })
}

impl MissionStore {
    /// MISSION_COUNT: an upload of `count` items starts (an empty one clears).
    pub fn begin(&mut self, count: u16, link: usize, partner: (u8, u8), now_s: f64) -> MavMessage {
        self.upload = Some(Upload {
            count,
            items: Vec::new(),
            link,
            partner,
            last_request_s: now_s,
            retries: 0,
        });
        request(partner, 0)
    }

    /// Is an upload from `link` under way?
    pub fn uploading_on(&self, link: usize) -> bool {
        self.upload.as_ref().is_some_and(|u| u.link == link)
    }

    /// An item of the upload; out-of-sequence items are asked for again.
    pub fn item(
        &mut self,
        item: MISSION_ITEM_INT_DATA,
        now_s: f64,
        geo: &GeoOrigin,
        home_m: &Vector3<f64>,
    ) -> Option<Step> {
        let u = self.upload.as_mut()?;
        let next = u.items.len() as u16;
        if item.seq != next {
            return Some(Step::Reply(request(u.partner, next)));
        }
        u.items.push(item);
        u.last_request_s = now_s;
        u.retries = 0;
        if (u.items.len() as u16) < u.count {
            return Some(Step::Reply(request(u.partner, next + 1)));
        }
        let u = self.upload.take().expect("upload under way");
        let kind = MavMissionType::MAV_MISSION_TYPE_MISSION;
        Some(match to_skein(&u.items, geo, home_m) {
            Ok(flown) => {
                self.items = u.items;
                Step::Finished(
                    flown,
                    ack(u.partner, MavMissionResult::MAV_MISSION_ACCEPTED, kind),
                )
            }
            Err((result, why)) => Step::Refused(ack(u.partner, result, kind), why),
        })
    }

    /// A request to resend, or the upload's cancellation, when an item is overdue:
    /// (link, message).
    pub fn overdue(&mut self, now_s: f64) -> Option<(usize, MavMessage)> {
        let u = self.upload.as_mut()?;
        if now_s - u.last_request_s < REQUEST_RETRY_S {
            return None;
        }
        if u.retries >= REQUEST_RETRIES {
            let u = self.upload.take().expect("upload under way");
            let m = ack(
                u.partner,
                MavMissionResult::MAV_MISSION_OPERATION_CANCELLED,
                MavMissionType::MAV_MISSION_TYPE_MISSION,
            );
            return Some((u.link, m));
        }
        u.retries += 1;
        u.last_request_s = now_s;
        Some((u.link, request(u.partner, u.items.len() as u16)))
    }

    /// The item `seq` for a download, addressed to `partner`.
    pub fn download(&self, seq: u16, partner: (u8, u8)) -> Option<MISSION_ITEM_INT_DATA> {
        let mut item = self.items.get(seq as usize)?.clone();
        item.target_system = partner.0;
        item.target_component = partner.1;
        Some(item)
    }
}

fn is_global(frame: MavFrame) -> bool {
    matches!(
        frame,
        MavFrame::MAV_FRAME_GLOBAL
            | MavFrame::MAV_FRAME_GLOBAL_INT
            | MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT
            | MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    )
}

/// MISSION_ITEM (degrees as floats) as MISSION_ITEM_INT (degrees × 10⁷).
pub fn int_of_float(m: &MISSION_ITEM_DATA) -> MISSION_ITEM_INT_DATA {
    let scale = if is_global(m.frame) { 1e7 } else { 1e4 };
    MISSION_ITEM_INT_DATA {
        param1: m.param1,
        param2: m.param2,
        param3: m.param3,
        param4: m.param4,
        x: (m.x as f64 * scale).round() as i32,
        y: (m.y as f64 * scale).round() as i32,
        z: m.z,
        seq: m.seq,
        command: m.command,
        target_system: m.target_system,
        target_component: m.target_component,
        frame: m.frame,
        current: m.current,
        autocontinue: m.autocontinue,
        mission_type: m.mission_type,
    }
}

/// The inverse of [`int_of_float`], for MISSION_REQUEST.
pub fn float_of_int(m: &MISSION_ITEM_INT_DATA) -> MISSION_ITEM_DATA {
    let scale = if is_global(m.frame) { 1e7 } else { 1e4 };
    MISSION_ITEM_DATA {
        param1: m.param1,
        param2: m.param2,
        param3: m.param3,
        param4: m.param4,
        x: (m.x as f64 / scale) as f32,
        y: (m.y as f64 / scale) as f32,
        z: m.z,
        seq: m.seq,
        command: m.command,
        target_system: m.target_system,
        target_component: m.target_component,
        frame: m.frame,
        current: m.current,
        autocontinue: m.autocontinue,
        mission_type: m.mission_type,
    }
}

type Refusal = (MavMissionResult, String);

/// A global item's position in Skein's world: latitude and longitude on the
/// tangent plane at `geo`; the altitude above mean sea level, or above home in
/// the relative frames.
fn position_of(
    m: &MISSION_ITEM_INT_DATA,
    geo: &GeoOrigin,
    home_m: &Vector3<f64>,
) -> Result<Vector3<f64>, Refusal> {
    let (lat, lon) = (m.x as f64 / 1e7, m.y as f64 / 1e7);
    let z = m.z as f64;
    if !z.is_finite() {
        return Err((
            MavMissionResult::MAV_MISSION_INVALID_PARAM7,
            format!("item {}: altitude not finite", m.seq),
        ));
    }
    let p = geo.local_enu(lat, lon, geo.alt_m);
    let height = match m.frame {
        MavFrame::MAV_FRAME_GLOBAL | MavFrame::MAV_FRAME_GLOBAL_INT => z - geo.alt_m,
        MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT | MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT => {
            home_m.z + z
        }
        other => {
            return Err((
                MavMissionResult::MAV_MISSION_UNSUPPORTED_FRAME,
                format!("item {}: frame {other:?} (only global frames)", m.seq),
            ))
        }
    };
    Ok(Vector3::new(p.x, p.y, height))
}

/// The camera and gimbal mission items PX4 takes (its mission parser's list;
/// MAVSDK's mission plugin and QGroundControl's surveys write them): taken and
/// passed over, no payload being simulated.
const PAYLOAD_COMMANDS: [MavCmd; 17] = [
    MavCmd::MAV_CMD_DO_TRIGGER_CONTROL,
    MavCmd::MAV_CMD_DO_DIGICAM_CONTROL,
    MavCmd::MAV_CMD_DO_MOUNT_CONFIGURE,
    MavCmd::MAV_CMD_DO_MOUNT_CONTROL,
    MavCmd::MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW,
    MavCmd::MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE,
    MavCmd::MAV_CMD_SET_CAMERA_FOCUS,
    MavCmd::MAV_CMD_SET_CAMERA_MODE,
    MavCmd::MAV_CMD_SET_CAMERA_SOURCE,
    MavCmd::MAV_CMD_IMAGE_START_CAPTURE,
    MavCmd::MAV_CMD_IMAGE_STOP_CAPTURE,
    MavCmd::MAV_CMD_VIDEO_START_CAPTURE,
    MavCmd::MAV_CMD_VIDEO_STOP_CAPTURE,
    MavCmd::MAV_CMD_DO_CONTROL_VIDEO,
    MavCmd::MAV_CMD_DO_SET_CAM_TRIGG_DIST,
    MavCmd::MAV_CMD_DO_SET_CAM_TRIGG_INTERVAL,
    MavCmd::MAV_CMD_OBLIQUE_SURVEY,
];

/// The uploaded items as Skein mission items, or the first refusal.
pub fn to_skein(
    items: &[MISSION_ITEM_INT_DATA],
    geo: &GeoOrigin,
    home_m: &Vector3<f64>,
) -> Result<Vec<MissionItem>, Refusal> {
    items
        .iter()
        .map(|m| {
            let finite_or = |v: f32| (v as f64).is_finite().then_some(v as f64);
            Ok(match m.command {
                MavCmd::MAV_CMD_NAV_WAYPOINT | MavCmd::MAV_CMD_NAV_LOITER_TIME => {
                    let hold_s = finite_or(m.param1).unwrap_or(0.0).max(0.0);
                    let radius = if m.command == MavCmd::MAV_CMD_NAV_WAYPOINT {
                        finite_or(m.param2).filter(|r| *r > 0.0)
                    } else {
                        None
                    };
                    MissionItem::Waypoint {
                        position_m: position_of(m, geo, home_m)?,
                        acceptance_radius_m: radius,
                        hold_s,
                        yaw_rad: finite_or(m.param4).map(|d| yaw_enu_from_ned(d.to_radians())),
                    }
                }
                MavCmd::MAV_CMD_NAV_TAKEOFF => MissionItem::Takeoff {
                    altitude_m: position_of(m, geo, home_m)?.z,
                },
                MavCmd::MAV_CMD_NAV_LAND => MissionItem::Land {
                    at_m: (m.x != 0 || m.y != 0)
                        .then(|| position_of(m, geo, home_m).map(|p| [p.x, p.y]))
                        .transpose()?,
                },
                MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH => MissionItem::ReturnToLaunch,
                MavCmd::MAV_CMD_DO_CHANGE_SPEED => MissionItem::ChangeSpeed {
                    // −1 (no change) and NaN are ignored by the vehicle.
                    speed_mps: m.param2 as f64,
                },
                c if PAYLOAD_COMMANDS.contains(&c) => MissionItem::Payload,
                other => {
                    return Err((
                        MavMissionResult::MAV_MISSION_UNSUPPORTED,
                        format!("item {}: {other:?} is not supported", m.seq),
                    ))
                }
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn waypoint(seq: u16, lat: f64, lon: f64, alt: f32) -> MISSION_ITEM_INT_DATA {
        MISSION_ITEM_INT_DATA {
            seq,
            x: (lat * 1e7) as i32,
            y: (lon * 1e7) as i32,
            z: alt,
            command: MavCmd::MAV_CMD_NAV_WAYPOINT,
            frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            param4: f32::NAN,
            ..Default::default()
        }
    }

    #[test]
    fn an_upload_asks_for_each_item_in_turn_and_converts_them() {
        let geo = GeoOrigin::default();
        let home = Vector3::new(1.0, 2.0, 0.5);
        let mut store = MissionStore::default();
        let first = store.begin(2, 0, (245, 190), 0.0);
        assert!(
            matches!(first, MavMessage::MISSION_REQUEST_INT(r) if r.seq == 0 && r.target_system == 245)
        );
        // Out of sequence: asked for 0 again.
        let w1 = waypoint(1, geo.lat_deg + 1e-4, geo.lon_deg, 10.0);
        assert!(matches!(
            store.item(w1.clone(), 0.1, &geo, &home),
            Some(Step::Reply(MavMessage::MISSION_REQUEST_INT(r))) if r.seq == 0
        ));
        let w0 = waypoint(0, geo.lat_deg, geo.lon_deg, 10.0);
        assert!(matches!(
            store.item(w0, 0.2, &geo, &home),
            Some(Step::Reply(MavMessage::MISSION_REQUEST_INT(r))) if r.seq == 1
        ));
        let Some(Step::Finished(flown, MavMessage::MISSION_ACK(a))) =
            store.item(w1, 0.3, &geo, &home)
        else {
            panic!("not finished")
        };
        assert_eq!(a.mavtype, MavMissionResult::MAV_MISSION_ACCEPTED);
        assert_eq!(store.items.len(), 2);
        let MissionItem::Waypoint {
            position_m,
            yaw_rad,
            ..
        } = flown[1]
        else {
            panic!("{:?}", flown[1])
        };
        // 1e-4° of latitude north is 11.1 m; 10 m above home.
        assert!(
            (position_m - Vector3::new(0.0, 11.13, 10.5)).norm() < 0.01,
            "{position_m}"
        );
        assert_eq!(yaw_rad, None);
        assert_eq!(store.download(1, (1, 1)).unwrap().target_system, 1);
    }

    #[test]
    fn camera_and_gimbal_items_are_taken_and_keep_their_places() {
        let geo = GeoOrigin::default();
        let mut items = vec![waypoint(0, 47.3978, 8.5456, 10.0)];
        for (seq, command) in [
            (1, MavCmd::MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW),
            (2, MavCmd::MAV_CMD_IMAGE_START_CAPTURE),
        ] {
            items.push(MISSION_ITEM_INT_DATA {
                seq,
                command,
                frame: MavFrame::MAV_FRAME_MISSION,
                ..Default::default()
            });
        }
        items.push(waypoint(3, 47.3979, 8.5456, 10.0));
        let flown = to_skein(&items, &geo, &Vector3::zeros()).unwrap();
        assert_eq!(flown.len(), 4);
        assert_eq!(flown[1], MissionItem::Payload);
        assert_eq!(flown[2], MissionItem::Payload);
        assert!(matches!(flown[3], MissionItem::Waypoint { .. }));
    }

    #[test]
    fn unsupported_items_and_frames_are_refused_and_overdue_items_asked_again() {
        let geo = GeoOrigin::default();
        let mut bad = waypoint(0, 47.0, 8.0, 5.0);
        bad.command = MavCmd::MAV_CMD_DO_SET_SERVO;
        let e = to_skein(&[bad], &geo, &Vector3::zeros()).unwrap_err();
        assert_eq!(e.0, MavMissionResult::MAV_MISSION_UNSUPPORTED);
        let mut local = waypoint(0, 47.0, 8.0, 5.0);
        local.frame = MavFrame::MAV_FRAME_LOCAL_NED;
        let e = to_skein(&[local], &geo, &Vector3::zeros()).unwrap_err();
        assert_eq!(e.0, MavMissionResult::MAV_MISSION_UNSUPPORTED_FRAME);
        let mut store = MissionStore::default();
        store.begin(3, 1, (1, 1), 0.0);
        assert!(store.overdue(0.1).is_none());
        let mut asked = 0;
        let mut t = 0.0;
        loop {
            t += REQUEST_RETRY_S;
            match store.overdue(t) {
                Some((1, MavMessage::MISSION_REQUEST_INT(_))) => asked += 1,
                Some((1, MavMessage::MISSION_ACK(a))) => {
                    assert_eq!(a.mavtype, MavMissionResult::MAV_MISSION_OPERATION_CANCELLED);
                    break;
                }
                other => panic!("{other:?}"),
            }
        }
        assert_eq!(asked, REQUEST_RETRIES);
        assert!(!store.uploading_on(1));
    }

    #[test]
    fn float_items_round_trip() {
        let w = waypoint(3, 47.3977, 8.5456, 25.0);
        let back = int_of_float(&float_of_int(&w));
        assert!((back.x - w.x).abs() <= 50 && (back.y - w.y).abs() <= 50);
        assert_eq!(back.seq, 3);
    }
}
