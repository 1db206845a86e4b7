//! Frame, Cartesian-vector, Jacobian and mass-matrix helpers: known values in known slots,
//! and round trips.

use fri_protocol::{CartVector, Frame, Jacobian, MassMatrix};
use nalgebra::{
    Isometry3, Matrix3, Point3, Rotation3, SMatrix, Translation3, UnitQuaternion, Vector3, Vector6,
};

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol
}

#[test]
fn rz_90_lands_in_the_documented_slots() {
    // Rz(90°): x -> y, y -> -x.
    let r = Matrix3::new(
        0.0, -1.0, 0.0, //
        1.0, 0.0, 0.0, //
        0.0, 0.0, 1.0,
    );
    let p = Vector3::new(1.0, 2.0, 3.0);
    let f = Frame::from_rotation_translation(&r, &p);
    assert_eq!(
        f.0,
        [
            0.0, -1.0, 0.0, 1.0, //
            1.0, 0.0, 0.0, 2.0, //
            0.0, 0.0, 1.0, 3.0,
        ]
    );
    assert_eq!(f.rotation(), r);
    assert_eq!(f.translation(), p);

    let iso = f.to_isometry();
    let q = iso * Point3::new(1.0, 0.0, 0.0);
    assert!((q - Point3::new(1.0, 3.0, 3.0)).norm() < 1e-12, "{q}");
    assert!(close(iso.rotation.angle(), std::f64::consts::FRAC_PI_2, 1e-12));
    assert!(close(iso.rotation.axis().unwrap().z, 1.0, 1e-12));

    let from_iso = Frame::from_isometry(&Isometry3::from_parts(
        Translation3::new(1.0, 2.0, 3.0),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::FRAC_PI_2),
    ));
    for (a, b) in from_iso.0.iter().zip(f.0.iter()) {
        assert!((a - b).abs() < 1e-7, "{:?} vs {:?}", from_iso.0, f.0);
    }
}

#[test]
fn identity_frame() {
    let iso = Frame::IDENTITY.to_isometry();
    assert_eq!(iso, Isometry3::identity());
    assert_eq!(Frame::from_isometry(&Isometry3::identity()), Frame::IDENTITY);
    assert_eq!(Frame::default().0, [0.0; 12]);
}

#[test]
fn frame_round_trips_through_isometry() {
    for (roll, pitch, yaw) in
        [(0.3, -1.1, 2.0), (3.1, 0.2, -0.4), (0.0, 1.5, 0.0), (-2.9, -0.7, 3.0)]
    {
        let rot = Rotation3::from_euler_angles(roll, pitch, yaw);
        let iso = Isometry3::from_parts(
            Translation3::new(0.5, -0.25, 1.125),
            UnitQuaternion::from_rotation_matrix(&rot),
        );
        let frame = Frame::from_isometry(&iso);
        let back = frame.to_isometry();
        assert!(back.rotation.angle_to(&iso.rotation) < 1e-6);
        assert!((back.translation.vector - iso.translation.vector).norm() < 1e-7);
        // Rotation block exactly as stored.
        let m = frame.rotation();
        for i in 0..3 {
            for j in 0..3 {
                assert!(close(m[(i, j)], rot[(i, j)], 1e-7));
                assert_eq!(m[(i, j)] as f32, frame.0[4 * i + j]);
            }
        }
        // f32 -> f64 -> f32 is exact.
        assert_eq!(
            Frame::from_rotation_translation(&frame.rotation(), &frame.translation()),
            frame
        );
    }
}

#[test]
fn cart_vector_orders() {
    let force = Vector3::new(1.0, 2.0, 3.0);
    let torque = Vector3::new(4.0, 5.0, 6.0); // Tx Ty Tz
    let w = CartVector::from_linear_angular(&force, &torque);
    // Wire order Fx Fy Fz Tz Ty Tx.
    assert_eq!(w.0, [1.0, 2.0, 3.0, 6.0, 5.0, 4.0]);
    assert_eq!(w.linear(), force);
    assert_eq!(w.angular(), torque);
    assert_eq!(w.to_conventional(), Vector6::new(1.0, 2.0, 3.0, 4.0, 5.0, 6.0));
    assert_eq!(CartVector::from_conventional(&w.to_conventional()), w);
    assert_eq!(
        CartVector::from_conventional(&Vector6::new(10.0, 20.0, 30.0, 40.0, 50.0, 60.0)).0,
        [10.0, 20.0, 30.0, 60.0, 50.0, 40.0]
    );
}

/// J[i][j] = 10 i + j in KUKA row order.
fn numbered_jacobian() -> Jacobian {
    Jacobian(core::array::from_fn(|k| (10 * (k / 7) + k % 7) as f32))
}

#[test]
fn jacobian_kuka_order_is_row_major() {
    let j = numbered_jacobian().to_kuka_order();
    for r in 0..6 {
        for c in 0..7 {
            assert_eq!(j[(r, c)], (10 * r + c) as f64);
        }
    }
}

#[test]
fn jacobian_row_swap_matches_hand_expectation() {
    let conv = numbered_jacobian().to_conventional();
    #[rustfmt::skip]
    let expected = SMatrix::<f64, 6, 7>::from_row_slice(&[
         0.0,  1.0,  2.0,  3.0,  4.0,  5.0,  6.0, // x
        10.0, 11.0, 12.0, 13.0, 14.0, 15.0, 16.0, // y
        20.0, 21.0, 22.0, 23.0, 24.0, 25.0, 26.0, // z
        50.0, 51.0, 52.0, 53.0, 54.0, 55.0, 56.0, // rx = wire row 5
        40.0, 41.0, 42.0, 43.0, 44.0, 45.0, 46.0, // ry = wire row 4
        30.0, 31.0, 32.0, 33.0, 34.0, 35.0, 36.0, // rz = wire row 3
    ]);
    assert_eq!(conv, expected);
}

#[test]
fn jacobian_of_a_z_joint_is_written_to_wire_row_3() {
    // Joint 1 rotates about the z axis at the TCP: conventional column (0 0 0, 0 0 1).
    let mut conv = SMatrix::<f64, 6, 7>::zeros();
    conv[(5, 0)] = 1.0;
    conv[(3, 1)] = -2.0; // joint 2 about -x, scaled
    let wire = Jacobian::from_conventional(&conv);
    let mut expected = [0.0f32; 42];
    expected[3 * 7] = 1.0; // row rz, column 0
    expected[5 * 7 + 1] = -2.0; // row rx, column 1
    assert_eq!(wire.0, expected);
    assert_eq!(wire.to_conventional(), conv);
}

#[test]
fn jacobian_round_trips() {
    let j = numbered_jacobian();
    assert_eq!(Jacobian::from_kuka_order(&j.to_kuka_order()), j);
    assert_eq!(Jacobian::from_conventional(&j.to_conventional()), j);
    let m = SMatrix::<f64, 6, 7>::from_fn(|r, c| 0.5 * r as f64 - 0.125 * c as f64);
    assert_eq!(Jacobian::from_conventional(&m).to_conventional(), m);
    assert_eq!(Jacobian::from_kuka_order(&m).to_kuka_order(), m);
}

#[test]
fn mass_matrix_is_row_major() {
    // Deliberately asymmetric so the order shows.
    let m = SMatrix::<f64, 7, 7>::from_fn(|i, j| (10 * i + j) as f64);
    let wire = MassMatrix::from_matrix(&m);
    assert_eq!(wire.0[1], 1.0); // M[0][1]
    assert_eq!(wire.0[7], 10.0); // M[1][0]
    assert_eq!(wire.0[48], 66.0); // M[6][6]
    assert_eq!(wire.to_matrix(), m);
    assert_eq!(MassMatrix::from_matrix(&wire.to_matrix()), wire);
}
