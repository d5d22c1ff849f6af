//! Small fixed-size 3-vector / 3x3-matrix arithmetic and the rotation builders used by `eval`.

pub(crate) type Vec3 = [f64; 3];
pub(crate) type Mat3 = [[f64; 3]; 3];

pub(crate) fn add_vec(a: Vec3, b: Vec3) -> Vec3 {
    std::array::from_fn(|i| a[i] + b[i])
}

pub(crate) fn sub_vec(a: Vec3, b: Vec3) -> Vec3 {
    std::array::from_fn(|i| a[i] - b[i])
}

pub(crate) fn scale_vec(k: f64, a: Vec3) -> Vec3 {
    a.map(|x| k * x)
}

pub(crate) fn add_mat(a: Mat3, b: Mat3) -> Mat3 {
    std::array::from_fn(|i| add_vec(a[i], b[i]))
}

pub(crate) fn sub_mat(a: Mat3, b: Mat3) -> Mat3 {
    std::array::from_fn(|i| sub_vec(a[i], b[i]))
}

pub(crate) fn scale_mat(k: f64, a: Mat3) -> Mat3 {
    a.map(|row| scale_vec(k, row))
}

pub(crate) fn dot(a: Vec3, b: Vec3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

pub(crate) fn cross(a: Vec3, b: Vec3) -> Vec3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

pub(crate) fn norm(a: Vec3) -> f64 {
    dot(a, a).sqrt()
}

pub(crate) fn mat_vec(m: Mat3, v: Vec3) -> Vec3 {
    m.map(|row| dot(row, v))
}

pub(crate) fn transpose(m: Mat3) -> Mat3 {
    std::array::from_fn(|i| std::array::from_fn(|j| m[j][i]))
}

pub(crate) fn mat_mul(a: Mat3, b: Mat3) -> Mat3 {
    let bt = transpose(b);
    std::array::from_fn(|i| std::array::from_fn(|j| dot(a[i], bt[j])))
}

pub(crate) fn skew(v: Vec3) -> Mat3 {
    [[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]]
}

pub(crate) fn diag(v: Vec3) -> Mat3 {
    std::array::from_fn(|i| std::array::from_fn(|j| if i == j { v[i] } else { 0.0 }))
}

pub(crate) fn eye() -> Mat3 {
    diag([1.0; 3])
}

pub(crate) fn trace(m: Mat3) -> f64 {
    m[0][0] + m[1][1] + m[2][2]
}

pub(crate) fn rot_x(a: f64) -> Mat3 {
    let (s, c) = a.sin_cos();
    [[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]]
}

pub(crate) fn rot_y(a: f64) -> Mat3 {
    let (s, c) = a.sin_cos();
    [[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]]
}

pub(crate) fn rot_z(a: f64) -> Mat3 {
    let (s, c) = a.sin_cos();
    [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
}

/// FRD body to ENU: `T * rot_z(yaw) * rot_y(pitch) * rot_x(roll)`, with `T` taking NED to ENU.
pub(crate) fn rot_body_to_enu(roll: f64, pitch: f64, yaw: f64) -> Mat3 {
    const NED_TO_ENU: Mat3 = [[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]];
    let body_to_ned = mat_mul(rot_z(yaw), mat_mul(rot_y(pitch), rot_x(roll)));
    mat_mul(NED_TO_ENU, body_to_ned)
}

/// ENU to ECEF: the columns are the east, north and up unit vectors in ECEF.
pub(crate) fn rot_enu_to_ecef(lat: f64, lon: f64) -> Mat3 {
    let (slat, clat) = lat.sin_cos();
    let (slon, clon) = lon.sin_cos();
    let east = [-slon, clon, 0.0];
    let north = [-slat * clon, -slat * slon, clat];
    let up = [clat * clon, clat * slon, slat];
    transpose([east, north, up])
}

#[cfg(test)]
pub(crate) fn det(m: Mat3) -> f64 {
    dot(m[0], cross(m[1], m[2]))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    const TOL: f64 = 1e-12;

    fn close_vec(a: Vec3, b: Vec3) -> bool {
        a.iter().zip(b).all(|(x, y)| (x - y).abs() < TOL)
    }

    fn close_mat(a: Mat3, b: Mat3) -> bool {
        a.iter().zip(b).all(|(x, y)| close_vec(*x, y))
    }

    fn column(m: Mat3, j: usize) -> Vec3 {
        [m[0][j], m[1][j], m[2][j]]
    }

    fn assert_rotation(m: Mat3) {
        assert!(
            close_mat(mat_mul(m, transpose(m)), eye()),
            "not orthonormal: {m:?}"
        );
        assert!((det(m) - 1.0).abs() < TOL, "det {}", det(m));
    }

    #[test]
    fn hand_computed_products() {
        let a = [[1.0, 2.0, 3.0], [4.0, 5.0, 6.0], [7.0, 8.0, 10.0]];
        let b = [[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 2.0]];
        // Multiplying by b on the right swaps columns 0 and 1 and doubles column 2.
        assert_eq!(
            mat_mul(a, b),
            [[2.0, 1.0, 6.0], [5.0, 4.0, 12.0], [8.0, 7.0, 20.0]]
        );
        assert_eq!(mat_vec(a, [1.0, 0.0, -1.0]), [-2.0, -2.0, -3.0]);
        assert_eq!(cross([1.0, 0.0, 0.0], [0.0, 1.0, 0.0]), [0.0, 0.0, 1.0]);
        assert_eq!(cross([1.0, 2.0, 3.0], [4.0, 5.0, 6.0]), [-3.0, 6.0, -3.0]);
        assert_eq!(dot([1.0, 2.0, 3.0], [4.0, 5.0, 6.0]), 32.0);
        assert_eq!(norm([3.0, 4.0, 12.0]), 13.0);
        assert_eq!(trace(a), 16.0);
        assert_eq!(det(a), -3.0);
    }

    #[test]
    fn skew_times_vector_is_cross_product() {
        let pairs = [
            ([1.0, 2.0, 3.0], [4.0, 5.0, 6.0]),
            ([-0.3, 7.1, 2.2], [0.5, -1.0, 9.0]),
            ([0.0, 0.0, 1.0], [1.0, 0.0, 0.0]),
        ];
        for (a, b) in pairs {
            assert!(close_vec(mat_vec(skew(a), b), cross(a, b)));
        }
    }

    #[test]
    fn axis_rotations_turn_axes_the_right_handed_way() {
        let (x, y, z) = ([1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]);
        assert!(close_vec(mat_vec(rot_z(FRAC_PI_2), x), y));
        assert!(close_vec(mat_vec(rot_x(FRAC_PI_2), y), z));
        assert!(close_vec(mat_vec(rot_y(FRAC_PI_2), z), x));
        for a in [0.3, -1.2, 2.9] {
            for r in [rot_x(a), rot_y(a), rot_z(a)] {
                assert_rotation(r);
            }
        }
    }

    #[test]
    fn body_to_enu_points_the_nose_and_wings_correctly() {
        let deg = std::f64::consts::PI / 180.0;
        let nose = [1.0, 0.0, 0.0];
        let right_wing = [0.0, 1.0, 0.0];
        let belly = [0.0, 0.0, 1.0];
        // Level, heading north: nose north, right wing east, belly down.
        let level = rot_body_to_enu(0.0, 0.0, 0.0);
        assert!(close_vec(mat_vec(level, nose), [0.0, 1.0, 0.0]));
        assert!(close_vec(mat_vec(level, right_wing), [1.0, 0.0, 0.0]));
        assert!(close_vec(mat_vec(level, belly), [0.0, 0.0, -1.0]));
        // Heading 90 degrees (east): nose east, right wing south.
        let east = rot_body_to_enu(0.0, 0.0, 90.0 * deg);
        assert!(close_vec(mat_vec(east, nose), [1.0, 0.0, 0.0]));
        assert!(close_vec(mat_vec(east, right_wing), [0.0, -1.0, 0.0]));
        // Pitch up 30 degrees: the nose gains a positive up component sin(30) = 0.5.
        let climb = rot_body_to_enu(0.0, 30.0 * deg, 0.0);
        let n = mat_vec(climb, nose);
        assert!((n[2] - 0.5).abs() < TOL && n[2] > 0.0);
        // Roll right 20 degrees: the right wing tip goes down.
        let bank = rot_body_to_enu(20.0 * deg, 0.0, 0.0);
        assert!((mat_vec(bank, right_wing)[2] + (20.0 * deg).sin()).abs() < TOL);
        for (r, p, y) in [(0.1, 0.2, 0.3), (-1.0, 0.7, 4.0), (3.0, -1.4, -2.0)] {
            assert_rotation(rot_body_to_enu(r, p, y));
        }
    }

    #[test]
    fn body_to_enu_matches_the_documented_closed_form() {
        for (ga, th, psi) in [
            (0.1_f64, 0.2_f64, 0.3_f64),
            (-1.0, 0.7, 4.0),
            (2.5, -1.1, -0.4),
        ] {
            let (sg, cg) = ga.sin_cos();
            let (st, ct) = th.sin_cos();
            let (sp, cp) = psi.sin_cos();
            let closed = [
                [ct * sp, sg * st * sp + cg * cp, cg * st * sp - sg * cp],
                [ct * cp, sg * st * cp - cg * sp, cg * st * cp + sg * sp],
                [st, -sg * ct, -cg * ct],
            ];
            assert!(close_mat(rot_body_to_enu(ga, th, psi), closed));
        }
    }

    #[test]
    fn enu_to_ecef_columns_are_the_local_axes() {
        // At lat 0, lon 0: east is ECEF y, north is ECEF z, up is ECEF x.
        let m = rot_enu_to_ecef(0.0, 0.0);
        assert!(close_mat(
            m,
            [[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]
        ));
        // At the north pole, up is ECEF z.
        assert!(close_vec(
            column(rot_enu_to_ecef(FRAC_PI_2, 0.4), 2),
            [0.0, 0.0, 1.0]
        ));
        // Independent oracle: on the unit sphere p(lat, lon), east and north are the normalized
        // partial derivatives by lon and lat, and up is p itself (finite differences).
        let sphere = |lat: f64, lon: f64| [lat.cos() * lon.cos(), lat.cos() * lon.sin(), lat.sin()];
        let h = 1e-6;
        for (lat, lon) in [(0.7, -1.3), (-0.4, 2.8), (1.2, 0.1)] {
            let m = rot_enu_to_ecef(lat, lon);
            assert_rotation(m);
            let d_lon = scale_vec(0.5 / h, sub_vec(sphere(lat, lon + h), sphere(lat, lon - h)));
            let d_lat = scale_vec(0.5 / h, sub_vec(sphere(lat + h, lon), sphere(lat - h, lon)));
            let unit = |v: Vec3| scale_vec(1.0 / norm(v), v);
            let fd_close = |a: Vec3, b: Vec3| a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-8);
            assert!(fd_close(column(m, 0), unit(d_lon)));
            assert!(fd_close(column(m, 1), unit(d_lat)));
            assert!(close_vec(column(m, 2), sphere(lat, lon)));
        }
    }
}
