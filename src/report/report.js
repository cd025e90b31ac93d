// The script of report.html (embedded into the nslslam binary at build time, inlined into every
// report as a module). The page's plots are static SVG; this checks that they are all there,
// builds the interactive 3D view with the three.js that the page carries (imported from a Blob
// URL: no network), and sets #report-status: "ok", "ok-2d" (no WebGL: a message stands in for
// the 3D view), or "error: ..." (set by the page's error handlers, which win).

const statusEl = document.getElementById('report-status');

function setStatus(state) {
  if (window.__reportError) return;
  statusEl.textContent = state;
}

function bytesOf(id) {
  const text = document.getElementById(id).textContent.trim();
  const bin = atob(text);
  const out = new Uint8Array(bin.length);
  for (let i = 0; i < bin.length; ++i) out[i] = bin.charCodeAt(i);
  return out;
}

// Asked on a throwaway canvas: three.js logs a console error before it throws when it cannot get
// a context, and a page without WebGL is not an error.
function webglAvailable() {
  try {
    const canvas = document.createElement('canvas');
    const gl = canvas.getContext('webgl2') || canvas.getContext('webgl');
    if (!gl) return false;
    const lose = gl.getExtension('WEBGL_lose_context');
    if (lose) lose.loseContext();
    return true;
  } catch (e) {
    return false;
  }
}

function checkPlots() {
  const expected = Number(document.body.dataset.plots);
  const found = document.querySelectorAll('svg.plot').length;
  if (found !== expected) throw new Error(`report: ${found} of ${expected} plots in the page`);
}

// A minimal orbit / pan / zoom about a target, with `up` the world's up (three's OrbitControls is
// a separate file; this is all the view needs).
function orbit(THREE, camera, canvas, target, up, forward, radius, render) {
  // A horizontal basis (e1, e2) around up.
  const helper = Math.abs(up.z) < 0.9 ? new THREE.Vector3(0, 0, 1) : new THREE.Vector3(1, 0, 0);
  const e1 = new THREE.Vector3().crossVectors(up, helper).normalize();
  const e2 = new THREE.Vector3().crossVectors(up, e1).normalize();
  // Home: behind the cameras' mean viewing direction, 35 degrees above the horizon.
  const home = {
    az: Math.atan2(-forward.dot(e2), -forward.dot(e1)),
    el: 0.6,
    dist: radius * 2.2,
    target: target.clone(),
  };
  let az = home.az, el = home.el, dist = home.dist;
  const place = () => {
    const c = Math.cos(el);
    camera.position.copy(target)
        .addScaledVector(e1, dist * c * Math.cos(az))
        .addScaledVector(e2, dist * c * Math.sin(az))
        .addScaledVector(up, dist * Math.sin(el));
    camera.up.copy(up);
    camera.lookAt(target);
    camera.near = Math.max(dist * 0.01, 1e-3);
    camera.far = dist + radius * 20;
    camera.updateProjectionMatrix();
    render();
  };
  let drag = null;
  canvas.addEventListener('pointerdown', (ev) => {
    drag = {x: ev.clientX, y: ev.clientY, pan: ev.button !== 0 || ev.shiftKey};
    try {
      canvas.setPointerCapture(ev.pointerId);  // drags that leave the canvas keep going
    } catch (e) {
      // Not an active pointer (a synthetic event): the drag works without the capture.
    }
  });
  canvas.addEventListener('pointermove', (ev) => {
    if (!drag) return;
    const dx = ev.clientX - drag.x, dy = ev.clientY - drag.y;
    drag.x = ev.clientX;
    drag.y = ev.clientY;
    if (drag.pan) {
      const right = camera.getWorldDirection(new THREE.Vector3()).cross(camera.up).normalize();
      const k = dist * 0.0016;
      target.addScaledVector(right, -dx * k).addScaledVector(camera.up, dy * k);
    } else {
      az -= dx * 0.008;
      el = Math.max(-1.5, Math.min(1.5, el + dy * 0.008));
    }
    place();
  });
  const end = (ev) => {
    drag = null;
    if (canvas.hasPointerCapture(ev.pointerId)) canvas.releasePointerCapture(ev.pointerId);
  };
  canvas.addEventListener('pointerup', end);
  canvas.addEventListener('pointercancel', end);
  canvas.addEventListener('contextmenu', (ev) => ev.preventDefault());
  canvas.addEventListener('wheel', (ev) => {
    ev.preventDefault();
    dist = Math.max(radius * 0.02, Math.min(radius * 50, dist * Math.exp(ev.deltaY * 0.0012)));
    place();
  }, {passive: false});
  canvas.addEventListener('dblclick', () => {
    az = home.az;
    el = home.el;
    dist = home.dist;
    target.copy(home.target);
    place();
  });
  place();
}

async function build3d() {
  const box = document.getElementById('view3d-canvas');
  const data = JSON.parse(document.getElementById('view-data').textContent);
  if (!webglAvailable()) {
    box.classList.add('no-webgl');
    box.textContent = 'This browser offers no WebGL, so there is no 3D view here; the plots ' +
        'above do not need it.';
    return false;
  }
  const url = URL.createObjectURL(
      new Blob([document.getElementById('three-src').textContent], {type: 'text/javascript'}));
  let THREE;
  try {
    THREE = await import(url);
  } finally {
    URL.revokeObjectURL(url);
  }
  const width = box.clientWidth || 1200, height = box.clientHeight || 600;
  const renderer = new THREE.WebGLRenderer({antialias: true, preserveDrawingBuffer: true});
  renderer.setPixelRatio(window.devicePixelRatio || 1);
  renderer.setSize(width, height);
  renderer.setClearColor(0x1e2126, 1);
  box.appendChild(renderer.domElement);
  const scene = new THREE.Scene();

  if (data.points > 0) {
    const geometry = new THREE.BufferGeometry();
    geometry.setAttribute('position',
        new THREE.BufferAttribute(new Float32Array(bytesOf('view-points').buffer), 3));
    geometry.setAttribute('color', new THREE.BufferAttribute(bytesOf('view-colors'), 3, true));
    const material = new THREE.PointsMaterial({size: 2, sizeAttenuation: false, vertexColors: true});
    scene.add(new THREE.Points(geometry, material));
  }
  // Trajectories on top of the points (no depth test): they matter more than the walls that
  // would hide them. A line is one pixel wide in WebGL, so every pose also gets a dot.
  const addLine = (xyz, color, dot) => {
    if (!xyz || xyz.length < 6) return;
    const geometry = new THREE.BufferGeometry();
    geometry.setAttribute('position', new THREE.BufferAttribute(new Float32Array(xyz), 3));
    const line = new THREE.Line(geometry, new THREE.LineBasicMaterial({color, depthTest: false}));
    const dots = new THREE.Points(geometry, new THREE.PointsMaterial(
        {color, size: dot, sizeAttenuation: false, depthTest: false}));
    const start = new THREE.BufferGeometry();
    start.setAttribute('position', new THREE.BufferAttribute(new Float32Array(xyz.slice(0, 3)), 3));
    const first = new THREE.Points(start, new THREE.PointsMaterial(
        {color, size: 9, sizeAttenuation: false, depthTest: false}));
    for (const o of [line, dots, first]) {
      o.renderOrder = 1;
      scene.add(o);
    }
  };
  // The reference's dots are larger: where the two coincide it shows as the estimate's border.
  addLine(data.reference, 0x4aa3ff, 6);
  addLine(data.estimate, 0xff7a1a, 3);

  const up = new THREE.Vector3(...data.up).normalize();
  const target = new THREE.Vector3(...data.target);
  const camera = new THREE.PerspectiveCamera(50, width / height, 0.01, 1000);
  const render = () => renderer.render(scene, camera);
  const forward = new THREE.Vector3(...data.forward);
  orbit(THREE, camera, renderer.domElement, target, up, forward, Math.max(data.radius, 0.05),
        render);
  window.addEventListener('resize', () => {
    const w = box.clientWidth;
    if (!w) return;
    renderer.setSize(w, height);
    camera.aspect = w / height;
    camera.updateProjectionMatrix();
    render();
  });
  return true;
}

async function main() {
  checkPlots();
  const with3d = await build3d();
  setStatus(with3d ? 'ok' : 'ok-2d');
}

main().catch((e) => {
  window.__reportFail(e && e.message ? e.message : String(e));
  console.error('report:', e);
});
