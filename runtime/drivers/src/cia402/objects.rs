//! Object dictionary indices used by the drivers: CiA 301 communication objects and the CiA 402
//! drive-profile objects of the EPOS4 (domain notes, "Hardware interfaces").

// CiA 301 communication profile.
pub const DEVICE_TYPE: u16 = 0x1000;
pub const ERROR_REGISTER: u16 = 0x1001;
/// UNSIGNED32, µs: the SYNC period the node should expect.
pub const COMMUNICATION_CYCLE_PERIOD: u16 = 0x1006;
/// VISIBLE_STRING.
pub const MANUFACTURER_DEVICE_NAME: u16 = 0x1008;
/// ARRAY of UNSIGNED32: node id (bits 23..16) and time in ms (bits 15..0) per monitored node.
pub const CONSUMER_HEARTBEAT_TIME: u16 = 0x1016;
/// UNSIGNED16, ms.
pub const PRODUCER_HEARTBEAT_TIME: u16 = 0x1017;
pub const IDENTITY: u16 = 0x1018;
/// DOMAIN (CiA 302): program download, the writable segmented object of the simulator.
pub const PROGRAM_DATA: u16 = 0x1F50;

// CiA 402 drive profile.
/// INTEGER16: what the drive does when the connection is lost (3 = quick stop).
pub const ABORT_CONNECTION_OPTION: u16 = 0x6007;
pub const CONTROLWORD: u16 = 0x6040;
pub const STATUSWORD: u16 = 0x6041;
/// INTEGER16: quick stop option code (2 = quick stop ramp, then switch on disabled).
pub const QUICK_STOP_OPTION: u16 = 0x605A;
/// INTEGER8.
pub const MODES_OF_OPERATION: u16 = 0x6060;
/// INTEGER8.
pub const MODES_OF_OPERATION_DISPLAY: u16 = 0x6061;
/// INTEGER32, increments.
pub const POSITION_ACTUAL: u16 = 0x6064;
/// UNSIGNED32, increments.
pub const FOLLOWING_ERROR_WINDOW: u16 = 0x6065;
/// INTEGER32, rpm (velocity unit of the EPOS4 default 0x60A9).
pub const VELOCITY_ACTUAL: u16 = 0x606C;
/// INTEGER16, per mille of the motor rated torque.
pub const TARGET_TORQUE: u16 = 0x6071;
/// UNSIGNED16, per mille of the motor rated torque.
pub const MAX_TORQUE: u16 = 0x6072;
/// UNSIGNED32, mN·m.
pub const MOTOR_RATED_TORQUE: u16 = 0x6076;
/// INTEGER16, per mille of the motor rated torque.
pub const TORQUE_ACTUAL: u16 = 0x6077;
/// INTEGER16, per mille of the motor rated current.
pub const CURRENT_ACTUAL: u16 = 0x6078;
/// ARRAY of INTEGER32, increments: sub 1 minimum, sub 2 maximum.
pub const SOFTWARE_POSITION_LIMIT: u16 = 0x607D;
/// UNSIGNED32, rpm.
pub const MAX_MOTOR_SPEED: u16 = 0x6080;
/// INTEGER16, per mille of the motor rated torque.
pub const TORQUE_OFFSET: u16 = 0x60B2;
/// RECORD: sub 1 period value (UNSIGNED8), sub 2 period index (INTEGER8, power of ten, s).
pub const INTERPOLATION_TIME_PERIOD: u16 = 0x60C2;

/// CiA 402 mode of operation: cyclic synchronous position.
pub const MODE_CSP: i8 = 8;
/// CiA 402 mode of operation: cyclic synchronous velocity.
pub const MODE_CSV: i8 = 9;
/// CiA 402 mode of operation: cyclic synchronous torque.
pub const MODE_CST: i8 = 10;

/// Device profile number in the low 16 bits of 0x1000 for a CiA 402 drive.
pub const PROFILE_CIA402: u32 = 402;

/// 0x6007 value: quick stop when the connection (heartbeat, NMT operational) is lost.
pub const ABORT_CONNECTION_QUICK_STOP: i16 = 3;
