// The web study's page: consent, instructions, the lobby, the game in a 3D view, the questions
// and the completion code. It talks to the server over one WebSocket (benchmarks/web_study/server.py).
import * as THREE from 'three';
import { OrbitControls } from '/static/OrbitControls.js';

const $ = (id) => document.getElementById(id);
const SCREENS = ['connecting', 'consent', 'instructions', 'lobby', 'game', 'questions', 'done'];
const COLORS = ['#d94f3d', '#3d8fd9', '#e0a020', '#8a4fd9', '#3daa5c', '#777777'];

// What the page measured, for the browser test and the docs: key press (or click) to outcome shown.
window.hagbench = { latencies: [], screen: 'connecting', outcomes: [], pushes: 0, frames: 0 };

let socket = null;
let settings = null;
let consentVersion = null;
let windowOpen = false;
let pushedAt = null;
let lastOutcome = '';
let countdown = null;

function show(name) {
  for (const screen of SCREENS) $(`screen-${screen}`).hidden = screen !== name;
  window.hagbench.screen = name;
}

function send(message) {
  if (socket && socket.readyState === WebSocket.OPEN) socket.send(JSON.stringify(message));
}

// -- the 3D view ---------------------------------------------------------------------------------

const view = { renderer: null, scene: null, camera: null, controls: null, links: {}, object: null,
               arrows: null, force: null, directions: [] };

function material(rgba) {
  return new THREE.MeshStandardMaterial({ color: new THREE.Color(rgba[0], rgba[1], rgba[2]), roughness: 0.7,
                                          metalness: 0.05 });
}

function label(text, color) {
  const canvas = document.createElement('canvas');
  canvas.width = canvas.height = 64;
  const g = canvas.getContext('2d');
  g.fillStyle = color; g.beginPath(); g.arc(32, 32, 28, 0, 2 * Math.PI); g.fill();
  g.fillStyle = '#fff'; g.font = 'bold 38px sans-serif'; g.textAlign = 'center'; g.textBaseline = 'middle';
  g.fillText(text, 32, 34);
  const sprite = new THREE.Sprite(new THREE.SpriteMaterial({ map: new THREE.CanvasTexture(canvas), depthTest: false }));
  sprite.scale.set(0.05, 0.05, 0.05);
  return sprite;
}

function buildScene(message) {
  const holder = $('view');
  holder.innerHTML = '';
  const renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
  renderer.setSize(holder.clientWidth, holder.clientHeight);
  holder.appendChild(renderer.domElement);
  const scene = new THREE.Scene();
  scene.background = new THREE.Color('#dde3ea');
  const camera = new THREE.PerspectiveCamera(40, holder.clientWidth / holder.clientHeight, 0.01, 20);
  camera.up.set(0, 0, 1);
  scene.add(new THREE.HemisphereLight('#ffffff', '#8899aa', 1.6));
  const sun = new THREE.DirectionalLight('#ffffff', 1.8);
  sun.position.set(1, -1, 2);
  scene.add(sun);

  const half = message.table.half_extents;
  const table = new THREE.Mesh(new THREE.BoxGeometry(2 * half[0], 2 * half[1], 2 * half[2]), material(message.table.rgba));
  table.position.set(0, 0, -half[2]);
  scene.add(table);

  view.links = {};
  for (const link of message.links) {
    const group = new THREE.Group();
    const rgba = link.finger ? [0.85, 0.45, 0.2, 1] : [0.72, 0.74, 0.78, 1];
    for (const shape of link.shapes) {
      let geometry;
      if (shape.kind === 'box') {
        geometry = new THREE.BoxGeometry(shape.size[0], shape.size[1], shape.size[2]);
      } else {
        geometry = new THREE.CylinderGeometry(shape.size[0], shape.size[0], shape.size[1], 24);
        geometry.rotateX(Math.PI / 2);  // three's cylinders stand along y, the robot's along z
      }
      const mesh = new THREE.Mesh(geometry, material(rgba));
      mesh.matrixAutoUpdate = false;
      mesh.matrix.fromArray(shape.matrix);
      group.add(mesh);
    }
    scene.add(group);
    view.links[link.name] = group;
  }

  const object = new THREE.Group();
  for (const part of message.object.parts) {
    const geometry = new THREE.BufferGeometry();
    geometry.setAttribute('position', new THREE.Float32BufferAttribute(part.vertices, 3));
    geometry.setIndex(part.faces);
    geometry.computeVertexNormals();
    object.add(new THREE.Mesh(geometry, material(message.object.rgba)));
  }
  scene.add(object);
  view.object = object;

  // The six pushes: an arrow and its key's number around the object, shown while the window is open.
  view.directions = message.directions;
  const arrows = new THREE.Group();
  message.directions.forEach((d, i) => {
    const unit = new THREE.Vector3(...d.unit);
    const arrow = new THREE.ArrowHelper(unit, unit.clone().multiplyScalar(-0.16), 0.11, COLORS[i], 0.035, 0.022);
    arrows.add(arrow);
    const tag = label(String(d.key), COLORS[i]);
    tag.position.copy(unit.clone().multiplyScalar(-0.19));
    arrows.add(tag);
  });
  arrows.visible = false;
  scene.add(arrows);
  view.arrows = arrows;
  view.force = new THREE.ArrowHelper(new THREE.Vector3(1, 0, 0), new THREE.Vector3(), 0.15, '#ff2222', 0.04, 0.025);
  view.force.visible = false;
  scene.add(view.force);

  camera.position.set(0.62, -0.72, 0.5);
  const controls = new OrbitControls(camera, renderer.domElement);
  controls.target.set(0, 0, 0.1);
  controls.update();
  Object.assign(view, { renderer, scene, camera, controls });
  renderer.setAnimationLoop(() => { controls.update(); renderer.render(scene, camera); });

  $('buttons').innerHTML = '';
  message.directions.forEach((d, i) => {
    const button = document.createElement('button');
    button.id = `push-${d.key}`;
    button.textContent = `${d.key}: ${d.name}`;
    button.style.background = COLORS[i];
    button.style.borderColor = COLORS[i];
    button.disabled = true;
    button.addEventListener('click', () => push(i));
    $('buttons').appendChild(button);
  });
}

function place(group, pose) {
  group.position.set(pose[0], pose[1], pose[2]);
  group.quaternion.set(pose[3], pose[4], pose[5], pose[6]);
}

function drawFrame(message) {
  window.hagbench.frames += 1;
  for (const [name, pose] of Object.entries(message.links)) if (view.links[name]) place(view.links[name], pose);
  if (view.object) {
    place(view.object, message.object);
    view.arrows.position.set(message.object[0], message.object[1], message.object[2]);
    const force = new THREE.Vector3(...message.force);
    const size = force.length();
    view.force.visible = size > 1e-6;
    if (view.force.visible) {
      const unit = force.clone().divideScalar(size);
      view.force.setDirection(unit);
      view.force.position.set(message.object[0], message.object[1], message.object[2]).addScaledVector(unit, -0.18);
    }
  }
  showStatus(message.status);
}

// -- the game ------------------------------------------------------------------------------------

const OUTCOMES = ['you snatched it!', 'robot held on', 'no push', 'grasp failed'];

function showStatus(text) {
  if (!text) return;
  const lines = text.split('\n').filter((line) => !line.startsWith('keys:'));
  const heading = lines[0] || '';
  $('heading').textContent = heading;
  $('score').textContent = lines[1] || '';
  const practice = heading.match(/PRACTICE (\d+)\/(\d+)/);
  const round = heading.match(/\(episode (\d+) of (\d+)\)/);
  if (practice) $('progress').textContent = `practice ${practice[1]} of ${practice[2]}`;
  else if (round) $('progress').textContent = `round ${round[1]} of ${round[2]}`;
  const last = lines.slice(2).join(' ');
  const outcome = OUTCOMES.find((o) => last.startsWith(o));
  if (outcome && last !== lastOutcome) {
    $('outcome').textContent = last;
    window.hagbench.outcomes.push(last);
    if (pushedAt !== null && (outcome === OUTCOMES[0] || outcome === OUTCOMES[1])) {
      window.hagbench.latencies.push(performance.now() - pushedAt);
      pushedAt = null;
    }
  } else if (!outcome && !last.startsWith('PUSH NOW')) {
    $('outcome').textContent = last;
  }
  lastOutcome = outcome ? last : '';
}

function setWindow(open, seconds) {
  windowOpen = open;
  for (const button of $('buttons').children) button.disabled = !open;
  if (view.arrows) view.arrows.visible = open;
  $('window-bar').classList.toggle('open', open);
  clearInterval(countdown);
  if (open) {
    $('outcome').textContent = '';
    const until = performance.now() + seconds * 1000;
    const tick = () => {
      const left = Math.max(0, (until - performance.now()) / 1000);
      $('window-text').textContent = `PUSH NOW: ${left.toFixed(1)} s left (press 1-6 or click; no choice is no push)`;
    };
    tick();
    countdown = setInterval(tick, 100);
  } else {
    $('window-text').textContent = 'Watch the robot.';
  }
}

function push(index) {
  if (!windowOpen) return;
  pushedAt = performance.now();
  window.hagbench.pushes += 1;
  send({ type: 'push', direction: index });
  setWindow(false, 0);
  $('window-text').textContent = `You pushed ${view.directions[index].name}.`;
}

document.addEventListener('keydown', (event) => {
  if (window.hagbench.screen !== 'game') return;
  const index = Number(event.key) - 1;
  if (Number.isInteger(index) && index >= 0 && index <= 5) push(index);
});

// -- the questions ---------------------------------------------------------------------------------

function buildQuestions(message) {
  const form = $('questions-form');
  form.innerHTML = '';
  const [low, high] = message.scale;
  for (const item of message.items) {
    const block = document.createElement('div');
    block.className = 'item';
    block.innerHTML = `<div>${item.text}</div><div class="small">${low}: strongly disagree, ${high}: strongly agree</div>`;
    const scale = document.createElement('div');
    scale.className = 'scale';
    for (let v = low; v <= high; v += 1) {
      const choice = document.createElement('label');
      choice.innerHTML = `<input type="radio" name="${item.key}" value="${v}"> ${v}`;
      scale.appendChild(choice);
    }
    block.appendChild(scale);
    form.appendChild(block);
  }
  const comment = document.createElement('div');
  comment.className = 'item';
  comment.innerHTML = '<div>Any comment on the session? (optional)</div><textarea name="comment" maxlength="1000"></textarea>';
  form.appendChild(comment);
  const submit = document.createElement('button');
  submit.type = 'submit';
  submit.id = 'submit-answers';
  submit.textContent = 'Send';
  form.appendChild(submit);
  form.onsubmit = (event) => {
    event.preventDefault();
    const data = new FormData(form);
    const answers = { type: 'answers', comment: data.get('comment') || '' };
    for (const item of message.items) answers[item.key] = data.get(item.key) ? Number(data.get(item.key)) : null;
    send(answers);
    submit.disabled = true;
    $('done-text').textContent = 'Saving your session...';
    show('done');
  };
}

// -- the connection ----------------------------------------------------------------------------------

function onMessage(message) {
  switch (message.type) {
    case 'hello':
      settings = message.settings;
      consentVersion = message.consent.version;
      $('consent-text').textContent = message.consent.text;
      $('consent-version').textContent = consentVersion;
      $('instr-seconds').textContent = settings.response_s;
      $('instr-practice').textContent = settings.practice;
      $('instr-rounds').textContent = settings.batches * settings.episodes_per_batch;
      if (message.state === 'consent') show('consent');
      break;
    case 'lobby':
      $('lobby-position').textContent = message.position;
      $('progress').textContent = `waiting: number ${message.position} in the queue`;
      show('lobby');
      break;
    case 'playing':
      $('progress').textContent = 'starting your robot...';
      show('game');
      break;
    case 'scene':
      show('game');
      buildScene(message);
      break;
    case 'frame':
      drawFrame(message);
      break;
    case 'window':
      setWindow(message.open, message.seconds || 0);
      break;
    case 'questions':
      setWindow(false, 0);
      buildQuestions(message);
      $('progress').textContent = 'questions';
      show('questions');
      break;
    case 'done': {
      const summary = message.summary;
      $('code').textContent = message.code || '';
      $('done-text').textContent = message.error ? `Your session stopped early (${message.error}).`
        : 'Your session is saved. Thank you for taking part.';
      if (summary) {
        $('summary').textContent = `The robot lifted the object ${summary.lifts} times in ${summary.episodes} rounds; ` +
          `you pushed ${summary.pushes} times and snatched it ${summary.snatched} times.`;
      }
      $('progress').textContent = 'done';
      show('done');
      break;
    }
    default:
      break;
  }
}

$('consent-box').addEventListener('change', () => { $('consent-next').disabled = !$('consent-box').checked; });
$('consent-next').addEventListener('click', () => show('instructions'));
$('start').addEventListener('click', () => {
  $('start').disabled = true;
  send({ type: 'consent', version: consentVersion, agree: true });
});

async function connect() {
  const pid = new URLSearchParams(location.search).get('pid');
  const joined = await fetch('/join', { method: 'POST', headers: { 'Content-Type': 'application/json' },
                                        body: JSON.stringify(pid ? { pid } : {}) });
  if (!joined.ok) {
    $('screen-connecting').textContent = (await joined.json()).error || 'The study cannot take you now.';
    return;
  }
  socket = new WebSocket(`${location.protocol === 'https:' ? 'wss' : 'ws'}://${location.host}/ws`);
  socket.onmessage = (event) => onMessage(JSON.parse(event.data));
  socket.onclose = () => {
    if (window.hagbench.screen !== 'done') {
      $('done-text').textContent = 'The connection was lost; your session so far is saved.';
      show('done');
    }
  };
}

connect();
