// 3D viewer of a session's meshes, with orbit controls: the result (the fitted hand coloured
// by its deviation from the scan, export/deviation.ply) and the registration (the registered
// template coloured by part inside the translucent scan).
// three.js comes from /vendor/ (npm, installed at build time); without it the
// viewer says so instead of failing silently.
let three = null;

async function loadThree() {
  if (three) return three;
  const probe = await fetch('/vendor/three/package.json', { credentials: 'same-origin' });
  if (!probe.ok) {
    let why = '';
    try { why = (await probe.json()).error; } catch (e) { /* not JSON */ }
    throw new Error(`3D viewer unavailable: ${why || 'three.js is not installed on this station'}`);
  }
  const [THREE, controls, ply] = await Promise.all([
    import('three'), import('three/addons/controls/OrbitControls.js'), import('three/addons/loaders/PLYLoader.js')]);
  three = { THREE, OrbitControls: controls.OrbitControls, PLYLoader: ply.PLYLoader };
  return three;
}

// One viewer per container (the result and the registration view may be open together).
const viewers = new Map();

export function closeViewer(container) {
  const v = viewers.get(container);
  if (!v) return;
  v.controls.dispose();
  v.renderer.dispose();
  for (const g of v.geometries) g.dispose();
  container.replaceChildren();
  viewers.delete(container);
}

// A PLY from the station, as geometry WebGL can take; {geometry, bytes, originalTriangles}
// (originalTriangles: from a decimated response's X-Mesh-Original-Faces, else null).
async function loadPly(THREE, PLYLoader, url) {
  const res = await fetch(url, { credentials: 'same-origin' });
  if (!res.ok) {
    let why = `HTTP ${res.status}`;
    try { why = (await res.json()).error; } catch (e) { /* not JSON */ }
    throw new Error(`3D viewer: ${why}`);
  }
  const body = await res.arrayBuffer();
  const original = res.headers.get('X-Mesh-Original-Faces');
  const geometry = new PLYLoader().parse(body);
  // The station writes coordinates as doubles, which WebGL cannot take: as floats.
  for (const [name, attr] of Object.entries(geometry.attributes))
    if (Array.isArray(attr.array) || attr.array instanceof Float64Array)
      geometry.setAttribute(name, new THREE.Float32BufferAttribute(attr.array, attr.itemSize));
  geometry.computeVertexNormals();
  return { geometry, bytes: body.byteLength, originalTriangles: original ? Number(original) : null };
}

// Shows `layers` in `container`: one URL (a PLY, with vertex colours or not), or a list of
// {url, opacity (default 1), color (for a mesh without vertex colours)} drawn in one frame, the
// first one centred; the translucent ones are drawn last. Resolves once the first frame is drawn
// with, per layer, {vertices, triangles, colors, bytes, originalTriangles}; for one URL, that
// layer's figures themselves.
export async function openViewer(container, layers) {
  const { THREE, OrbitControls, PLYLoader } = await loadThree();
  const probe = document.createElement('canvas');
  if (!probe.getContext('webgl2') && !probe.getContext('webgl')) throw new Error('3D viewer unavailable: this browser has no WebGL');
  const list = typeof layers === 'string' ? [{ url: layers }] : layers;
  const loaded = await Promise.all(list.map((l) => loadPly(THREE, PLYLoader, l.url)));
  closeViewer(container);
  loaded[0].geometry.computeBoundingSphere();
  const { center, radius } = loaded[0].geometry.boundingSphere;
  for (const l of loaded) l.geometry.translate(-center.x, -center.y, -center.z);

  const width = container.clientWidth || 640;
  const height = container.clientHeight || 480;
  const renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
  renderer.setPixelRatio(Math.min(window.devicePixelRatio || 1, 2));
  renderer.setSize(width, height);
  renderer.setClearColor(0xf4f6f8);
  const scene = new THREE.Scene();
  const camera = new THREE.PerspectiveCamera(35, width / height, radius / 100, radius * 20);
  camera.position.set(0, 0, radius * 3.2);
  scene.add(new THREE.HemisphereLight(0xffffff, 0x445566, 0.9));
  const sun = new THREE.DirectionalLight(0xffffff, 1.6);
  camera.add(sun);
  sun.position.set(1, 1, 2);
  scene.add(camera);
  const figures = loaded.map(({ geometry, bytes, originalTriangles }, i) => {
    const hasColors = !!geometry.getAttribute('color');
    const opacity = list[i].opacity ?? 1;
    const material = new THREE.MeshLambertMaterial({ vertexColors: hasColors, color: hasColors ? 0xffffff : (list[i].color ?? 0xc8b8a8),
      side: THREE.DoubleSide, transparent: opacity < 1, opacity, depthWrite: opacity >= 1 });
    const mesh = new THREE.Mesh(geometry, material);
    mesh.renderOrder = opacity < 1 ? 1 : 0;
    scene.add(mesh);
    const vertices = geometry.getAttribute('position').count;
    const triangles = geometry.index ? geometry.index.count / 3 : vertices / 3;
    return { vertices, triangles, colors: hasColors, bytes, originalTriangles };
  });
  const controls = new OrbitControls(camera, renderer.domElement);
  const render = () => renderer.render(scene, camera);
  controls.addEventListener('change', render);
  container.replaceChildren(renderer.domElement);
  viewers.set(container, { renderer, controls, geometries: loaded.map((l) => l.geometry) });
  render();
  return typeof layers === 'string' ? figures[0] : figures;
}
