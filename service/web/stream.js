// The DAG's bytes by HTTP Range requests, one section at a time, with the
// bytes counted as they arrive. Every request carries If-Range with the
// checksum the /meta gave (the ETag): a file rebuilt meanwhile answers 200
// with the whole new file instead, and the stream stops and says so rather
// than mixing levels of two files. No cookies or credentials go with them.
// A server that sends nothing for `stallSeconds` (the answer's head or the
// next bytes of its body) ends the request with a message: a stalled server
// never leaves the page waiting with no word.

export class StreamError extends Error {}

export let stallSeconds = 30;
export function setStallSeconds(seconds) {
  stallSeconds = seconds;
}

// fetch(url, init) whose answer and body each come within stallSeconds of
// the last progress: {response, read()}; read() is the body reader's read.
export async function fetchWatched(url, init) {
  const abort = new AbortController();
  let timer = 0;
  const arm = () => {
    clearTimeout(timer);
    timer = setTimeout(() => abort.abort(), stallSeconds * 1000);
  };
  const stalled = (e) => {
    clearTimeout(timer);
    if (abort.signal.aborted) throw new StreamError(`${url}: the server sent nothing for ${stallSeconds} s: reload the page`);
    throw e;
  };
  arm();
  const response = await fetch(url, { ...init, signal: abort.signal }).catch(stalled);
  arm();
  const reader = response.body.getReader();
  const read = async () => {
    const chunk = await reader.read().catch(stalled);
    if (chunk.done) clearTimeout(timer);
    else arm();
    return chunk;
  };
  const cancel = () => {
    clearTimeout(timer);
    reader.cancel().catch(() => {});
  };
  return { response, read, cancel };
}

// The bytes [offset, offset + length) of the DAG at `url`; onBytes(n) is
// called for every n bytes received.
export async function fetchRange(url, checksum, offset, length, onBytes) {
  const { response, read, cancel } = await fetchWatched(url, {
    headers: { Range: `bytes=${offset}-${offset + length - 1}`, 'If-Range': `"${checksum}"` },
    credentials: 'omit',
    referrerPolicy: 'no-referrer',
    cache: 'no-store',
  });
  const refuse = (message) => {
    cancel();
    throw new StreamError(message);
  };
  if (response.status === 200) refuse('the DAG changed on the server while it streamed: reload the page');
  if (response.status !== 206) refuse(`the server answered ${response.status} to a range of the DAG`);
  const range = response.headers.get('Content-Range') || '';
  const match = /^bytes (\d+)-(\d+)\/(\d+)$/.exec(range);
  if (!match || Number(match[1]) !== offset || Number(match[2]) !== offset + length - 1)
    refuse(`the server sent the range "${range}", not bytes ${offset}-${offset + length - 1}`);
  const bytes = new Uint8Array(length);
  let got = 0;
  for (;;) {
    const { done, value } = await read();
    if (done) break;
    if (got + value.length > length) refuse('the server sent more bytes than the range holds');
    bytes.set(value, got);
    got += value.length;
    onBytes(value.length);
  }
  if (got !== length) throw new StreamError(`the range ended after ${got} of ${length} bytes`);
  return bytes;
}
