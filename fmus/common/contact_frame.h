/* Shared by the contact FMUs: Modelica MultiBody frame_a inputs -> world quantities, and back.
 *
 * Inputs (Modelica names): frame_a.r_0[3] centre position (world, m); frame_a.R.T[3,3] transformation
 * world -> frame_a (row-major, so the wheel axle y_a in world coordinates is row 2); v_0[3] centre
 * velocity (world, m/s); frame_a.R.w[3] angular velocity resolved in frame_a (rad/s); terrain.point[3],
 * terrain.normal[3]: the contact plane the orchestrator offers (world).
 * Outputs: frame_a.f[3], frame_a.t[3], Modelica cut force and torque resolved in frame_a: what the
 * wheel exerts on this contact component, i.e. minus the force and torque on the wheel.
 * The arithmetic below follows cosim/terrain.py and contact_slaves/geometry.py operation by operation,
 * so that FMU and native slave give the same numbers.
 */
#define PI_ 3.141592653589793  /* Python math.pi, the same double */

typedef struct {
    double centre[3], axle[3], velocity[3], omega[3];
    double sinkage, e_x[3], e_z[3], v_forward, v_normal, v_lateral, spin;
} ContactKinematics;

static void cross3(const double a[3], const double b[3], double out[3]) {
    out[0] = a[1] * b[2] - a[2] * b[1];
    out[1] = a[2] * b[0] - a[0] * b[2];
    out[2] = a[0] * b[1] - a[1] * b[0];
}

/* r: r_0[0..2], T[3..11], v_0[12..14], w_a[15..17], point[18..20], normal[21..23] */
static void contact_kinematics(const double *r, double radius, ContactKinematics *k) {
    const double *T = r + 3;
    for (int i = 0; i < 3; i++) {
        k->centre[i] = r[i];
        k->axle[i] = T[3 + i];
        k->velocity[i] = r[12 + i];
        k->omega[i] = T[0 + i] * r[15] + T[3 + i] * r[16] + T[6 + i] * r[17]; /* T^T w_a */
    }
    const double *p = r + 18, *n = r + 21, *a = k->axle, *c = k->centre;
    double dot = n[0] * a[0] + n[1] * a[1] + n[2] * a[2];
    double dx = -(n[0] - dot * a[0]), dy = -(n[1] - dot * a[1]), dz = -(n[2] - dot * a[2]);
    double perp = sqrt(dx * dx + dy * dy + dz * dz);
    double height_of_centre = (c[0] - p[0]) * n[0] + (c[1] - p[1]) * n[1] + (c[2] - p[2]) * n[2];
    k->sinkage = radius * perp - height_of_centre;
    double ez[3] = {n[0] - dot * a[0], n[1] - dot * a[1], n[2] - dot * a[2]};
    double norm = sqrt(ez[0] * ez[0] + ez[1] * ez[1] + ez[2] * ez[2]);
    for (int i = 0; i < 3; i++) k->e_z[i] = ez[i] / norm;
    cross3(a, k->e_z, k->e_x);
    const double *v = k->velocity, *w = k->omega;
    k->v_forward = v[0] * k->e_x[0] + v[1] * k->e_x[1] + v[2] * k->e_x[2];
    k->v_normal = v[0] * k->e_z[0] + v[1] * k->e_z[1] + v[2] * k->e_z[2];
    k->v_lateral = v[0] * a[0] + v[1] * a[1] + v[2] * a[2];
    k->spin = w[0] * a[0] + w[1] * a[1] + w[2] * a[2];
}

static double slip_ratio(double spin, double radius, double v_forward, double eps) {
    double circumferential = spin * radius;
    double reference = fmax(fmax(fabs(circumferential), fabs(v_forward)), eps);
    return (circumferential - v_forward) / reference;
}

/* world force/torque on the wheel -> Modelica cut force/torque resolved in frame_a: -T F */
static void to_cut_in_frame_a(const double *T, const double force[3], const double torque[3], double *f, double *t) {
    for (int i = 0; i < 3; i++) {
        f[i] = -(T[3 * i] * force[0] + T[3 * i + 1] * force[1] + T[3 * i + 2] * force[2]);
        t[i] = -(T[3 * i] * torque[0] + T[3 * i + 1] * torque[1] + T[3 * i + 2] * torque[2]);
    }
}
