// GET /: the DAGs under the server's root, each with its preview and a link
// to its view. Previews are rendered one at a time by the server (another
// one meanwhile is 503, Retry-After 1), so they are asked for one after
// another, again a second later while the server is busy.

const list = document.getElementById('dags');
const status = document.getElementById('status');

function megabytes(n) {
  return `${(n / 2 ** 20).toFixed(1)} MB`;
}

async function loadPreviews(images) {
  for (const { img, src } of images) {
    for (let tries = 0; tries < 30; ++tries) {
      const response = await fetch(src, { credentials: 'omit', referrerPolicy: 'no-referrer' });
      if (response.ok) {
        img.src = URL.createObjectURL(await response.blob());
        break;
      }
      if (response.status !== 503) break;
      await new Promise((resolve) => setTimeout(resolve, 1000));
    }
  }
}

async function start() {
  const response = await fetch('/v1/dags', { credentials: 'omit', referrerPolicy: 'no-referrer' });
  if (!response.ok) throw new Error(`/v1/dags: ${response.status}`);
  const { dags } = await response.json();
  status.textContent = `${dags.length} DAG${dags.length === 1 ? '' : 's'}`;
  const images = [];
  for (const dag of dags) {
    const link = document.createElement('a');
    link.href = `/view/${encodeURIComponent(dag.id)}`;
    link.className = 'dag';
    const img = document.createElement('img');
    img.alt = `${dag.id}`;
    img.width = 256;
    img.height = 256;
    const caption = document.createElement('span');
    caption.textContent = `${dag.id} · ${2 ** dag.depth}³ · ${megabytes(dag.bytes)}`;
    link.append(img, caption);
    list.append(link);
    images.push({ img, src: `/v1/dags/${encodeURIComponent(dag.id)}/preview.png?width=256&height=256` });
  }
  await loadPreviews(images);
}

start().catch((e) => {
  status.textContent = String(e.message || e);
  console.error(`svodag: ${status.textContent}`);
});
