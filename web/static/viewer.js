// 3D viewer of a session's result: the fitted hand coloured by its deviation
// from the scan (export/deviation.ply, vertex colours), with orbit controls.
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

let current = null;

export function closeViewer() {
  if (!current) return;
  current.controls.dispose();
  current.renderer.dispose();
  current.geometry.dispose();
  current.container.replaceChildren();
  current = null;
}

// Shows `url` (a PLY with vertex colours) in `container`; resolves with
// {vertices, triangles, colors, bytes, originalTriangles} once the first frame is
// drawn (originalTriangles: from a decimated response's X-Mesh-Original-Faces, else null).
export async function openViewer(container, url) {
  const { THREE, OrbitControls, PLYLoader } = await loadThree();
  const probe = document.createElement('canvas');
  if (!probe.getContext('webgl2') && !probe.getContext('webgl')) throw new Error('3D viewer unavailable: this browser has no WebGL');
  const res = await fetch(url, { credentials: 'same-origin' });
  if (!res.ok) {
    let why = `HTTP ${res.status}`;
    try { why = (await res.json()).error; } catch (e) { /* not JSON */ }
    throw new Error(`3D viewer: ${why}`);
  }
  const body = await res.arrayBuffer();
  const original = res.headers.get('X-Mesh-Original-Faces');
  const geometry = new PLYLoader().parse(body);
  closeViewer();
  // The station writes coordinates as doubles, which WebGL cannot take: as floats.
  for (const [name, attr] of Object.entries(geometry.attributes))
    if (Array.isArray(attr.array) || attr.array instanceof Float64Array)
      geometry.setAttribute(name, new THREE.Float32BufferAttribute(attr.array, attr.itemSize));
  geometry.computeVertexNormals();
  geometry.computeBoundingSphere();
  const { center, radius } = geometry.boundingSphere;
  geometry.translate(-center.x, -center.y, -center.z);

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
  const hasColors = !!geometry.getAttribute('color');
  const material = new THREE.MeshLambertMaterial({ vertexColors: hasColors, color: hasColors ? 0xffffff : 0xc8b8a8, side: THREE.DoubleSide });
  scene.add(new THREE.Mesh(geometry, material));
  const controls = new OrbitControls(camera, renderer.domElement);
  const render = () => renderer.render(scene, camera);
  controls.addEventListener('change', render);
  container.replaceChildren(renderer.domElement);
  current = { container, renderer, controls, geometry };
  render();
  const vertices = geometry.getAttribute('position').count;
  const triangles = geometry.index ? geometry.index.count / 3 : vertices / 3;
  return { vertices, triangles, colors: hasColors, bytes: body.byteLength, originalTriangles: original ? Number(original) : null };
}
