// The orbit camera: a target, an azimuth around the vertical (y) axis from
// +z, an elevation above the horizontal plane, a distance and a vertical
// field of view, all in world units and degrees as `svodag render`'s
// cameras are (docs/rendering.md). It lives in the URL's fragment
// (#az=..&el=..&dist=..&tx=..&ty=..&tz=..&fov=..), so a view can be shared.

const keys = ['az', 'el', 'dist', 'tx', 'ty', 'tz', 'fov'];

export class OrbitCamera {
  constructor() {
    this.az = 35;
    this.el = 20;
    this.dist = 1;
    this.target = [0, 0, 0];
    this.fov = 30;
  }

  // The camera that frames the voxel box {lo, hi} as `svodag render`'s fit
  // camera does: the sphere around it, one voxel wider, fills the field of view.
  fit(plan, box) {
    const s = plan.voxelSize;
    const centre = [0, 1, 2].map((a) => 0.5 * (box.lo[a] + box.hi[a]));
    const radius = 0.5 * Math.hypot(box.hi[0] - box.lo[0], box.hi[1] - box.lo[1], box.hi[2] - box.lo[2]) + 1;
    this.target = centre.map((c, a) => plan.origin[a] + c * s);
    this.dist = (radius / Math.sin((this.fov * Math.PI) / 360)) * s;
  }

  // From a fragment such as "#az=30&el=10&..."; false when it names no
  // camera, or none the shader can trace in 32-bit floats for `plan`'s grid
  // (an eye past 2^40 voxels, or one its target cannot be told apart from).
  readFragment(fragment, plan) {
    const params = new URLSearchParams(fragment.replace(/^#/, ''));
    const values = {};
    for (const k of keys) {
      if (!params.has(k)) return false;
      const x = Number(params.get(k));
      if (!Number.isFinite(x)) return false;
      values[k] = x;
    }
    if (!(values.dist > 0) || !(values.fov > 0 && values.fov < 180)) return false;
    const read = new OrbitCamera();
    read.az = values.az;
    read.el = Math.max(-89.9, Math.min(89.9, values.el));
    read.dist = values.dist;
    read.target = [values.tx, values.ty, values.tz];
    read.fov = values.fov;
    if (!read.traceable(plan)) return false;
    Object.assign(this, read);
    return true;
  }

  // Whether the shader can trace this camera in 32-bit floats for `plan`'s
  // grid: its eye and directions finite within 2^40 voxels, the eye apart
  // from its target.
  traceable(plan) {
    const rays = this.rays(plan, 1, 1);
    const usable = (v) => v.every((x) => Number.isFinite(x) && Math.abs(x) <= 2 ** 40);
    return usable(rays.eye) && usable(rays.forward) && usable(rays.right) && length(rays.forward) >= 0.5;
  }

  copy() {
    return Object.assign(new OrbitCamera(), this, { target: [...this.target] });
  }

  fragment() {
    const values = { az: this.az, el: this.el, dist: this.dist, tx: this.target[0], ty: this.target[1], tz: this.target[2], fov: this.fov };
    return '#' + keys.map((k) => `${k}=${+values[k].toPrecision(10)}`).join('&');
  }

  // Where the eye is, in world units.
  position() {
    const az = (this.az * Math.PI) / 180, el = (this.el * Math.PI) / 180;
    const toCamera = [Math.cos(el) * Math.sin(az), Math.sin(el), Math.cos(el) * Math.cos(az)];
    return this.target.map((t, a) => t + toCamera[a] * this.dist);
  }

  orbit(degreesAcross, degreesUp) {
    this.az = (((this.az - degreesAcross) % 360) + 540) % 360 - 180;
    this.el = Math.max(-89.9, Math.min(89.9, this.el + degreesUp));
  }

  // Moves the target by a fraction of the view's height, right and up.
  pan(right, up) {
    const rays = this.rays({ origin: [0, 0, 0], voxelSize: 1 }, 1, 1);
    const span = 2 * this.dist * Math.tan((this.fov * Math.PI) / 360);
    this.target = this.target.map((t, a) => t + (rays.right[a] * right + rays.up[a] * up) * span);
  }

  zoom(factor) {
    this.dist = Math.max(1e-9, this.dist * factor);
  }

  // The camera in voxel space, as render/camera.cpp's cameraRays makes it for a
  // {"position", "target", "up": [0, 1, 0], "fov"} camera.
  rays(plan, width, height) {
    const toVoxels = (w) => w.map((x, a) => (x - plan.origin[a]) / plan.voxelSize);
    const eye = toVoxels(this.position());
    const forward = normalize(sub(toVoxels(this.target), eye));
    let upHint = [0, 1, 0];
    if (length(cross(forward, upHint)) < 1e-3) upHint = Math.abs(forward[2]) < 0.9 ? [0, 0, 1] : [1, 0, 0];
    const right = normalize(cross(forward, upHint));
    const up = cross(right, forward);
    return { eye, forward, right, up, tanHalfFov: Math.tan((this.fov * Math.PI) / 360), aspect: width / height };
  }
}

function sub(a, b) {
  return a.map((x, i) => x - b[i]);
}
function cross(a, b) {
  return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
}
function length(a) {
  return Math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]);
}
function normalize(a) {
  const l = length(a);
  return a.map((x) => x / l);
}
